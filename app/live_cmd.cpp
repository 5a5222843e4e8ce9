// primereach live — the live curation graph: live devices in (the live protocol), events, primes,
// discards and sequences out as they happen, and a dataset that grows on disk while it runs.
// Built into both binaries: with --checkpoint the graph has a generator, so primereach hands the
// command to primereach-model.
#include <malloc.h>
#include <filesystem>
#include <thread>
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "app/cli.hpp"
#include "app/live_cmd.hpp"
#include "app/run_cmd.hpp"
#include "app/stop_signals.hpp"
#include "nodes/live_source.hpp"

namespace pr::cli {

namespace {

std::string num(double v) { return fmt::format("{}", v); }

}  // namespace

int live_threads(int requested) {
  return requested > 0 ? requested : static_cast<int>(std::thread::hardware_concurrency()) + 4;
}

GraphSpec live_graph(const LiveArgs& a) {
  GraphSpec g;
  Params src;
  src.set("listen", a.listen);
  set_link_security(src, a.curve_key, "curve_allow", a.curve_allow, a.insecure);
  src.set("idle_s", num(a.idle_s));
  src.set("queue", fmt::format("{}", a.queue));
  src.set("progress_s", num(a.progress_s));
  src.set("counters", (std::filesystem::path(a.out) / "live_counters.json").string());
  if (a.duration_s > 0) src.set("duration_s", num(a.duration_s));
  if (a.stop_after > 0) src.set("stop_after", fmt::format("{}", a.stop_after));
  g.nodes.push_back({"live_source", src});
  g.nodes.push_back({"gaze_projector", {}});
  // The event source follows what each stream has: objects -> in_hand_detector; hands or body
  // without objects -> reach_detector; a client that declares `event` -> its own events (both
  // detectors stay silent on it: their StreamInfo rules).
  g.nodes.push_back({"in_hand_detector", {}});
  g.nodes.push_back({"reach_detector", {}});
  Params prime;
  prime.set("window_s", num(a.window_s));
  prime.set("near_miss_m", num(a.near_miss_m));
  g.nodes.push_back({"prime_detector", prime});
  Params cut;
  cut.set("min_movement_m", num(a.min_movement_m));
  g.nodes.push_back({"sequence_cutter", cut});
  g.nodes.push_back({"feature_encoder", {}});
  // The publisher comes before the generator, so sequences are published the moment they are cut;
  // generated motion goes to OUT/generated (the predictions folder `evaluate --pred` reads).
  if (!a.publish.empty() || !a.jsonl.empty()) {
    Params pub;
    if (!a.publish.empty()) {
      pub.set("publish", a.publish);
      set_link_security(pub, a.curve_key, "curve_allow", a.publish_allow.empty() ? a.curve_allow : a.publish_allow,
                        a.insecure);
    }
    if (!a.jsonl.empty()) pub.set("jsonl", a.jsonl);
    g.nodes.push_back({"live_publisher", pub});
  }
  if (!a.checkpoint.empty()) {
    Params gen;
    gen.set("out", (std::filesystem::path(a.out) / "generated").string());
    gen.set("checkpoint", a.checkpoint);
    gen.set("split", "all");
    gen.set("device", a.device);
    if (!a.condition.empty()) gen.set("condition", a.condition);
    if (a.dno_iters > 0) gen.set("dno_iters", fmt::format("{}", a.dno_iters));
    g.nodes.push_back({"generator", gen});
  }
  Params w;
  w.set("out", a.out);
  w.set("live", "true");
  w.set("index_every", fmt::format("{}", a.index_every));
  w.set("index_interval_s", num(a.index_interval_s));
  w.set("split_seed", fmt::format("{}", a.split_seed));
  g.nodes.push_back({"dataset_writer", w});
  return g;
}

void add_live(CLI::App& app, int& rc) {
  auto* cmd = app.add_subcommand(
      "live", "live curation: devices stream in over the live protocol; events, primes and sequences as they happen");
  auto a = std::make_shared<LiveArgs>();
  cmd->add_option("--listen", a->listen, "endpoint to bind for clients (PULL), e.g. tcp://*:5560")->required();
  cmd->add_option("--out", a->out, "dataset folder; grows while the session runs, reused on restart")->required();
  cmd->add_option("--publish", a->publish, "PUB endpoint for results as they happen (docs/live-output.md)");
  cmd->add_option("--curve-key", a->curve_key, "CURVE: this receiver's key pair, NAME.key (primereach keys generate)");
  cmd->add_option("--curve-allow", a->curve_allow, "CURVE: the devices allowed to send, a NAME.pub or a folder of them");
  cmd->add_option("--publish-allow", a->publish_allow, "CURVE: the subscribers allowed on --publish (default: --curve-allow)");
  cmd->add_flag("--insecure", a->insecure, "allow plain tcp endpoints that can leave this machine (no keys)");
  cmd->add_option("--events-jsonl", a->jsonl, "append the same results as JSON lines to this file");
  cmd->add_option("--checkpoint", a->checkpoint, "generate motion for each sequence with this model");
  cmd->add_option("--condition", a->condition, "generator condition (default: the model's)");
  cmd->add_option("--dno-iters", a->dno_iters, "generator noise-optimisation iterations (0 = none)");
  cmd->add_option("--device", a->device, "generator device: cpu or cuda")->capture_default_str();
  cmd->add_option("--idle-s", a->idle_s, "a stream silent this long (wall time) is ended")->capture_default_str()
      ->check(CLI::PositiveNumber);
  cmd->add_option("--queue", a->queue, "envelopes waiting for the graph before sample batches are dropped")
      ->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--window-s", a->window_s, "prime window w")->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--near-miss-m", a->near_miss_m, "near-miss distance")->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--min-movement", a->min_movement_m, "movement filter in metres (as curate)")->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--index-every", a->index_every, "rewrite index.json after this many new sequences")
      ->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--index-interval-s", a->index_interval_s, "... or after this many seconds")
      ->capture_default_str()->check(CLI::PositiveNumber);
  cmd->add_option("--split-seed", a->split_seed, "train/test split seed")->capture_default_str();
  cmd->add_option("--progress-s", a->progress_s, "progress line period (0 = none)")->capture_default_str()
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--duration-s", a->duration_s, "end after this long (default: until SIGINT/SIGTERM)")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--stop-after", a->stop_after, "end once this many sessions have ended and none is open")
      ->check(CLI::NonNegativeNumber);
  cmd->add_option("--threads", a->threads, "worker threads (0 = the cores + 4: some of them mostly wait)");
  auto print = std::make_shared<std::string>();
  add_print_graph(cmd, *print);
  cmd->callback([a, print, &rc] {
    try {
      if (!print->empty()) {
        print_graph(live_graph(*a), *print);
        rc = kOk;
        return;
      }
      std::filesystem::create_directories(a->out);
      GraphSpec spec = live_graph(*a);
      // SIGINT/SIGTERM end the session cleanly (open streams flushed, the index written).
      StopSignals signals("live", [] { LiveSource::request_stop(); });
      // A session runs for hours with many threads allocating: two malloc arenas keep the heap
      // from spreading over one arena per thread that happened to allocate (RSS then depends on
      // scheduling, not on the work).
      mallopt(M_ARENA_MAX, 2);
      RunOptions opt;
      opt.threads = live_threads(a->threads);
      opt.in_flight_per_file = 64;  // live batches are small; let the graph pipeline them
      rc = run_spec(spec, opt);
      spdlog::info("live: session over; dataset in {}", a->out);
    } catch (const std::exception& e) {
      spdlog::error("live: {}", e.what());
      rc = kUsage;
    }
  });
}

}  // namespace pr::cli
