// primereach replay — plays recordings into a live receiver as protocol clients, one PUSH socket
// and one thread per recording (one headset each), paced by capture time (nodes/live/replay.hpp).
#include <atomic>
#include <fstream>
#include <thread>
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "app/cli.hpp"
#include "app/stop_signals.hpp"
#include "graphs/registry.hpp"
#include "nodes/io/csv.hpp"
#include "nodes/live/replay.hpp"

namespace pr::cli {

namespace {

struct ReplayArgs {
  std::string format;
  std::vector<std::string> paths;
  std::string to, stream, gaze, report;
  live::ReplayOptions options;
  bool batch_given = false;
};

int run_replay(const ReplayArgs& a) {
  // SIGINT/SIGTERM end every stream cleanly: each sends bye and drains. First, before any reader
  // or stream starts a thread.
  std::atomic<bool> stop{false};
  StopSignals signals("replay", [&stop] { stop.store(true); });
  live::ReplayOptions o = a.options;
  if (!o.profile.empty() && a.batch_given && o.batch_ms != 100)
    spdlog::warn("replay: --batch-ms is ignored with --profile {} (its batch period is 100 ms)", o.profile);
  live::check(o);
  Params extra;
  if (!a.gaze.empty()) {
    if (a.format != "mps" && a.format != "adt") throw ConfigError("replay: --gaze applies to mps and adt folders");
    extra.set("gaze", a.gaze);
  }
  auto open_reader = [](const std::string& reader, const Params& p) { return Registry::instance().open(reader, p); };
  auto sources = live::replay_sources(open_reader, a.format, a.paths, extra);
  if (sources.empty()) throw ConfigError("replay: the paths hold no recordings");
  std::vector<std::string> recordings;
  for (const auto& s : sources) recordings.push_back(s.recording);
  const auto ids = live::stream_ids(recordings, a.stream);

  spdlog::info("replay: {} stream{} to {} (speed {}{}{})", ids.size(), ids.size() == 1 ? "" : "s", a.to,
               o.speed > 0 ? fmt::format("{}", o.speed) : std::string("max"),
               o.profile.empty() ? "" : ", profile " + o.profile, o.loop > 1 ? fmt::format(", {} loops", o.loop) : "");
  std::vector<live::ReplayCounts> results(sources.size());
  std::vector<std::thread> threads;
  for (std::size_t i = 0; i < sources.size(); ++i) {
    spdlog::info("replay: stream {} ← {} {}", ids[i], a.format, sources[i].recording);
    threads.emplace_back([&, i] {
      try {
        live::ReplayStream s(sources[i].open, ids[i], a.to, o);
        results[i] = s.run(stop);
      } catch (const std::exception& e) {
        results[i].stream = ids[i];
        results[i].error = fmt::format("replay {}: {}", ids[i], e.what());
        spdlog::error("{}", results[i].error);
      }
    });
  }
  for (auto& t : threads) t.join();

  int rc = kOk;
  nlohmann::json report;
  report["endpoint"] = a.to;
  report["format"] = a.format;
  report["streams"] = nlohmann::json::array();
  for (const auto& r : results) {
    report["streams"].push_back(live::to_json(r));
    if (!r.error.empty()) rc = kDataErr;
  }
  if (!a.report.empty()) {
    std::ofstream out(a.report);
    out << report.dump(2) << "\n";
    if (!out) {
      spdlog::error("replay: cannot write {}", a.report);
      rc = kSoftware;
    }
  }
  return rc;
}

}  // namespace

void add_replay(CLI::App& app, int& rc) {
  auto* cmd = app.add_subcommand("replay", "play recordings into a live receiver (live protocol client, paced)");
  auto a = std::make_shared<ReplayArgs>();
  cmd->add_option("--format", a->format, "adt | mps | hot3d | bvh")
      ->check(CLI::IsMember({"adt", "mps", "hot3d", "bvh"}))
      ->required();
  cmd->add_option("paths", a->paths, "recording folders / files (one stream per recording)")->required();
  cmd->add_option("--to", a->to, "receiver endpoint (tcp://HOST:PORT or ipc://PATH)")->required();
  cmd->add_option("--speed", a->options.speed, "device seconds per wall second (0 = as fast as possible)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_option("--stream", a->stream, "stream id (several recordings: ID-1, ID-2, ...; default the recording id)");
  cmd->add_option("--profile", a->options.profile, "gen2: Aria Gen 2 live rates (gaze 30 Hz, pose 10 Hz, hands 10 Hz)")
      ->check(CLI::IsMember({"gen2"}));
  cmd->add_option("--drop", a->options.drop, "probability that a sample message is dropped at the source")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  cmd->add_option("--jitter-ms", a->options.jitter_ms, "delay each sample message's send by U[0, J] ms (reorders)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_option("--loop", a->options.loop, "play each recording N times back to back in one stream")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  auto* batch = cmd->add_option("--batch-ms", a->options.batch_ms, "device time per sample batch")
                    ->check(CLI::PositiveNumber)
                    ->capture_default_str();
  cmd->add_option("--seed", a->options.seed, "seed of --drop and --jitter-ms")->capture_default_str();
  cmd->add_option("--gaze", a->gaze, "gaze file inside an MPS/ADT folder (as curate --gaze)");
  cmd->add_option("--max-gap", a->options.max_gap_s, "pacing: device-time gaps longer than this (s) are played this long")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--hwm", a->options.sndhwm, "messages queued towards the receiver before sends fail")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  cmd->add_option("--linger-ms", a->options.linger_ms, "how long closing waits for queued messages")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_option("--progress", a->options.progress_s, "progress log period in seconds (0: none)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_option("--report", a->report, "write the per-stream counts as JSON");
  cmd->callback([a, batch, &rc] {
    a->batch_given = batch->count() > 0;
    try {
      rc = run_replay(*a);
    } catch (const ConfigError& e) {
      spdlog::error("{}", e.what());
      rc = kUsage;
    } catch (const DataError& e) {
      spdlog::error("{}", e.what());
      rc = kDataErr;
    } catch (const std::exception& e) {
      spdlog::error("replay: {}", e.what());
      rc = kSoftware;
    }
  });
}

}  // namespace pr::cli
