// primereach curate
#include <filesystem>
#include <fmt/format.h>
#include <algorithm>
#include <iostream>
#include <spdlog/spdlog.h>

#include "app/cli.hpp"
#include "app/curation_graph.hpp"
#include "app/run_cmd.hpp"
#include "graphs/registry.hpp"
#include "graphs/runner.hpp"
#include "nodes/io/csv.hpp"

namespace pr::cli {

/// curate --shard I/N (app/shard_cmds.cpp).
int curate_shard(const CurateOptions& o, const std::string& shard, const std::string& manifest, const RunOptions& run);

std::string default_data_dir() {
  if (const char* d = std::getenv("PRIMEREACH_DATA")) return d;
  return "../shared/data";
}

void add_curate(CLI::App& app, int& rc) {
  auto* cmd = app.add_subcommand("curate", "recordings -> Prime & Reach sequences (index.json, joints/*.npy, stats.json)");
  auto o = std::make_shared<CurateOptions>();
  auto threads = std::make_shared<int>(0);
  auto print_graph = std::make_shared<std::string>();
  auto sequential = std::make_shared<bool>(false);
  auto shard = std::make_shared<std::string>();
  auto manifest = std::make_shared<std::string>();
  cmd->add_option("--format", o->format, "adt | hot3d | mps | hdepic | bvh")
      ->check(CLI::IsMember({"adt", "hot3d", "mps", "hdepic", "bvh"}));
  cmd->add_option("paths", o->paths, "recording folders / files; FORMAT:PATH (adt:, hot3d:, mps:, hdepic:, bvh:) mixes formats");
  cmd->add_option("--out", o->out, "dataset folder to write");
  cmd->add_option("--gaze-out", o->gaze_out, "write every world gaze ray as CSV ({recording} is replaced)");
  cmd->add_option("--eval", o->eval_out, "also evaluate the curated sequences (ground-truth row) into this folder");
  cmd->add_option("--gaze", o->gaze, "gaze file inside an MPS/ADT folder (default: the one under eye_gaze/)");
  cmd->add_option("--window", o->window_s, "prime window w in seconds")->capture_default_str();
  cmd->add_option("--near-miss", o->near_miss_m, "near-miss threshold in metres")->capture_default_str();
  cmd->add_option("--min-movement", o->min_movement_m, "movement filter in metres")->capture_default_str();
  cmd->add_option("--split-seed", o->split_seed, "seed of the 70/30 recording split")->capture_default_str();
  cmd->add_option("--hand-threshold", o->hand_threshold_m, "in-hand distance (default: 0.15 m)");
  cmd->add_option("--send", o->send, "run up to --split-after and send the rest to this endpoint (zmq)");
  cmd->add_option("--receive", o->receive, "receive from this endpoint and run the rest of the graph");
  cmd->add_option("--split-after", o->split_after, "where --send/--receive cut the graph")->capture_default_str();
  cmd->add_option("--curve-key", o->curve_key, "with --send/--receive: this end's CURVE key pair, NAME.key (keys generate)");
  cmd->add_option("--curve-server", o->curve_server, "with --send: the receiver's public key, NAME.pub");
  cmd->add_option("--curve-allow", o->curve_allow, "with --receive: the senders allowed in, a NAME.pub or a folder of them");
  cmd->add_flag("--insecure", o->insecure, "allow a plain tcp link that can leave this machine (no keys)");
  cmd->add_option("--sender-name", o->sender_name, "with --send: this process's name at the receiver (default HOST:PID)");
  cmd->add_option("--senders", o->senders, "with --receive: how many --send processes feed it (fan-in)")
      ->capture_default_str();
  cmd->add_option("--sender-timeout", o->sender_timeout_s,
                  "with --receive: a sender silent this many seconds without its end is dead: exit 70, no dataset "
                  "(default 10)");
  cmd->add_option("--threads", *threads, "worker threads (0 = all cores)");
  cmd->add_flag("--sequential", *sequential, "run on one thread without the flow graph");
  add_print_graph(cmd, *print_graph);
  cmd->add_option("--shard", *shard,
                  "I/N: curate only shard I of N (0-based) into --out SHARD_DIR, one atomic unit per recording; "
                  "a rerun skips complete units; `merge` joins the shards");
  cmd->add_option("--manifest", *manifest, "with --shard: the recordings of each shard (`primereach shards`), "
                                           "instead of the stable hash of the recording id");
  cmd->callback([o, threads, print_graph, sequential, shard, manifest, &rc] {
    try {
      if (!shard->empty()) {
        RunOptions opt;
        opt.threads = *threads;
        opt.sequential = *sequential;
        rc = curate_shard(*o, *shard, *manifest, opt);
        return;
      }
      if (!manifest->empty()) throw ConfigError("curate: --manifest goes with --shard");
      GraphSpec g = curation_graph(*o);
      if (!print_graph->empty()) {
        cli::print_graph(g, *print_graph);
        rc = kOk;
        return;
      }
      spdlog::info("graph: {}", g.to_line());
      RunOptions opt;
      opt.threads = *threads;
      opt.sequential = *sequential;
      opt.progress_interval_s = 2.0;
      rc = run_spec(g, opt, true);
    } catch (const ConfigError& e) {
      spdlog::error("{}", e.what());
      rc = kUsage;
    }
  });
}

}  // namespace pr::cli
