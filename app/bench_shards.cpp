// primereach bench shards — distributed curation on this machine: one `curate` of every
// recording against `slurm curate --shards N` (the local Slurm cluster when one answers, else
// --local N), the merge's time and peak memory at two sizes (streaming: the peak must not grow
// with the sequences), and an estimate for the paper's HD-EPIC + ADT + HOT3D on a 100-node cluster
// from the per-recording cost the shard units measured (unit.json "seconds").
//
// Every measurement is a child process of this binary (fork/exec), so wall time and peak RSS
// (wait4's ru_maxrss) are its own: the same command a user runs.
#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>
#include <spdlog/spdlog.h>
#include <sys/resource.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include "app/cli.hpp"
#include "nodes/node.hpp"
#include "nodes/sim/scenario.hpp"

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace pr::cli {
namespace {

struct Child {
  int rc = -1;
  double wall_s = 0, peak_mb = 0;
  double started = 0;  // wall clock, seconds since the epoch
};

double now_epoch_s() {
  return std::chrono::duration<double>(std::chrono::system_clock::now().time_since_epoch()).count();
}

double mtime_epoch_s(const fs::path& p) {
  struct stat st {};
  if (::stat(p.c_str(), &st) != 0) return 0;
  return static_cast<double>(st.st_mtim.tv_sec) + st.st_mtim.tv_nsec * 1e-9;
}

/// What the complete units under shards_dir/*/units say about their run: the curation seconds
/// they took (unit.json "seconds", summed), when the first began (its unit.json's mtime minus its
/// seconds) and when the last unit.json was written (every shard's work done).
struct UnitTimes {
  double seconds = 0, first_began = 1e300, last_done = 0;
};
UnitTimes unit_times(const fs::path& shards_dir) {
  UnitTimes t;
  for (const auto& shard : fs::directory_iterator(shards_dir))
    if (fs::is_directory(shard.path() / "units"))
      for (const auto& u : fs::directory_iterator(shard.path() / "units")) {
        std::ifstream in(u.path() / "unit.json");
        if (!in) continue;
        const double written = mtime_epoch_s(u.path() / "unit.json");
        const double seconds = json::parse(in).at("seconds").get<double>();
        t.seconds += seconds;
        t.first_began = std::min(t.first_began, written - seconds);
        t.last_done = std::max(t.last_done, written);
      }
  return t;
}

/// Runs this binary with `args` (stdout and stderr to `log`) and measures it.
Child run_self(const std::vector<std::string>& args, const std::string& log) {
  const std::string self = fs::read_symlink("/proc/self/exe").string();
  const auto t0 = std::chrono::steady_clock::now();
  const double started = now_epoch_s();
  const pid_t pid = ::fork();
  if (pid == 0) {
    std::FILE* f = std::freopen(log.c_str(), "w", stdout);
    if (!f || ::dup2(::fileno(stdout), 2) < 0) ::_exit(126);
    std::vector<char*> argv{const_cast<char*>(self.c_str())};
    for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
    argv.push_back(nullptr);
    ::execv(self.c_str(), argv.data());
    ::_exit(127);
  }
  int status = 0;
  rusage ru{};
  ::wait4(pid, &status, 0, &ru);
  Child c;
  c.rc = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  c.wall_s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  c.peak_mb = static_cast<double>(ru.ru_maxrss) / 1024.0;
  c.started = started;
  if (c.rc != 0) throw std::runtime_error(fmt::format("bench shards: `{}` failed (exit {}); see {}", args[0], c.rc, log));
  return c;
}

/// `count` generated recordings of `seconds` in `folder`, the layouts in turn adt, hot3d, bvh;
/// returned as FORMAT:PATH.
std::vector<std::string> recordings(const std::string& folder, int count, double seconds, std::uint64_t seed0) {
  std::vector<std::string> paths;
  const sim::ScenarioLayout layouts[] = {sim::ScenarioLayout::kAdt, sim::ScenarioLayout::kHot3d, sim::ScenarioLayout::kBvh};
  for (int i = 0; i < count; ++i) {
    sim::ScenarioOptions o;
    o.layout = layouts[i % 3];
    o.duration_s = seconds;
    o.objects = 8;
    o.seed = seed0 + static_cast<std::uint64_t>(i);
    const std::string name = fmt::format("rec{:03d}", i);
    o.out_dir = o.layout == sim::ScenarioLayout::kBvh ? fmt::format("{}/{}.bvh", folder, name) : folder + "/" + name;
    const std::string marker = o.out_dir + ".done";
    if (!fs::exists(marker)) {
      sim::write_scenario(o);
      std::ofstream(marker) << "generated\n";
    }
    paths.push_back(std::string(sim::layout_name(o.layout)) + ":" + o.out_dir);
  }
  return paths;
}

bool slurm_answers() {
  return std::system("command -v sbatch >/dev/null 2>&1 && squeue -h >/dev/null 2>&1") == 0;
}

/// Curates `paths` into N local shards (curate --shard i/N, one after the other), for the merge runs.
std::vector<std::string> local_shards(const std::vector<std::string>& paths, int n, const std::string& dir) {
  std::vector<std::string> shard_dirs;
  fs::create_directories(dir);
  for (int i = 0; i < n; ++i) {
    std::vector<std::string> args{"curate"};
    args.insert(args.end(), paths.begin(), paths.end());
    shard_dirs.push_back(fmt::format("{}/shard{}", dir, i));
    for (const auto& a : {std::string("--shard"), fmt::format("{}/{}", i, n), std::string("--out"), shard_dirs.back()})
      args.push_back(a);
    run_self(args, shard_dirs.back() + ".log");
  }
  return shard_dirs;
}

std::int64_t sequences_in(const std::string& dataset) {
  std::ifstream in(dataset + "/index.json");
  return static_cast<std::int64_t>(json::parse(in).at("sequences").size());
}

}  // namespace

void add_bench_shards(CLI::App& bench, int& rc) {
  auto* cmd = bench.add_subcommand("shards", "distributed curation: 1/2/4 shards under Slurm (or --local), the merge, "
                                             "and a 100-node estimate for HD-EPIC + ADT + HOT3D");
  struct Opts {
    int recordings = 12;
    double seconds = 120;
    std::vector<int> shards{1, 2, 4};
    int merge_scale = 4;
    std::string work = "runs/bench-shards";
    bool local = false;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--recordings", o->recordings, "generated recordings (adt, hot3d, bvh in turn)")->capture_default_str();
  cmd->add_option("--seconds", o->seconds, "length of each recording")->capture_default_str();
  cmd->add_option("--shards", o->shards, "shard counts to time")->capture_default_str()->delimiter(',');
  cmd->add_option("--merge-scale", o->merge_scale, "the second merge has this many times the recordings")
      ->capture_default_str();
  cmd->add_option("--work", o->work, "where recordings (kept) and runs go")->capture_default_str();
  cmd->add_flag("--local", o->local, "local processes (slurm curate --local N) even when Slurm answers");
  cmd->callback([o, &rc] {
    try {
      if (o->shards.empty() || o->recordings < 1 || o->merge_scale < 1)
        throw ConfigError("bench shards: --shards, --recordings and --merge-scale must be positive");
      const std::string work = fs::absolute(o->work).string();
      fs::create_directories(work + "/recordings");
      spdlog::info("bench shards: {} recordings of {} s in {}", o->recordings, o->seconds, work + "/recordings");
      const auto paths = recordings(work + "/recordings", o->recordings, o->seconds, 500);
      const bool slurm = !o->local && slurm_answers();
      const std::string engine = slurm ? "local Slurm cluster (sbatch array + afterok merge)" : "local processes";

      auto fresh = [&](const std::string& name) {
        const std::string d = work + "/" + name;
        fs::remove_all(d);
        fs::remove_all(d + ".work");
        return d;
      };
      std::vector<std::string> one_args{"curate"};
      one_args.insert(one_args.end(), paths.begin(), paths.end());
      const std::string one_dir = fresh("one");
      one_args.insert(one_args.end(), {"--out", one_dir});
      const Child one = run_self(one_args, work + "/one.log");
      const std::int64_t sequences = sequences_in(one_dir);

      std::vector<std::pair<int, Child>> sharded;
      for (int n : o->shards) {
        spdlog::info("bench shards: {} shards on {}", n, engine);
        const std::string out = fresh(fmt::format("shards-{}", n));
        std::vector<std::string> args{"slurm", "curate"};
        args.insert(args.end(), paths.begin(), paths.end());
        args.insert(args.end(), {"--shards", std::to_string(n), "--poll-s", "0.5", "--out", out});
        if (!slurm) args.insert(args.end(), {"--local", std::to_string(n)});
        sharded.emplace_back(n, run_self(args, out + ".log"));
        if (std::system(fmt::format("cmp -s {}/index.json {}/index.json", one_dir, out).c_str()) != 0)
          throw std::runtime_error(fmt::format("bench shards: {} shards gave another index.json than one curate", n));
      }

      // The merge: the largest sharded run's shards, and shards of merge_scale x the recordings.
      const int n_merge = o->shards.back();
      std::vector<std::string> merge_args{"merge"};
      for (int i = 0; i < n_merge; ++i) merge_args.push_back(fmt::format("{}/shards-{}.work/shards/{}", work, n_merge, i));
      const std::string merged = fresh("merged");
      merge_args.insert(merge_args.end(), {"--out", merged});
      const Child merge_small = run_self(merge_args, work + "/merge.log");
      spdlog::info("bench shards: {} more recordings for the large merge", o->recordings * (o->merge_scale - 1));
      // The first `recordings` of these are the ones above (same names and seeds).
      const auto big_paths = recordings(work + "/recordings", o->recordings * o->merge_scale, o->seconds, 500);
      const auto big_dirs = local_shards(big_paths, n_merge, fresh("merge-big-shards"));
      std::vector<std::string> big_args{"merge"};
      big_args.insert(big_args.end(), big_dirs.begin(), big_dirs.end());
      const std::string merged_big = fresh("merged-big");
      big_args.insert(big_args.end(), {"--out", merged_big});
      const Child merge_big = run_self(big_args, work + "/merge-big.log");
      const std::int64_t big_sequences = sequences_in(merged_big);

      std::cout << fmt::format("bench shards: {} generated recordings of {:.0f} s (adt, hot3d, bvh in turn), "
                               "{} sequences; {} cores; engine: {}\n\n",
                               o->recordings, o->seconds, sequences, std::thread::hardware_concurrency(), engine);
      // The sharded runs broken down by the files they wrote: the last unit.json (every shard's
      // work done) and the dataset's index.json (the merge job done); the rest is the wrapper
      // noticing it (squeue polls) and printing.
      std::cout << "| run | wall s | speed-up vs one curate | first unit began at s | last unit done at s | "
                   "dataset written at s |\n|---|---|---|---|---|---|\n";
      std::cout << fmt::format("| one `curate` (all cores) | {:.2f} | 1.00 | | | |\n", one.wall_s);
      for (const auto& [n, c] : sharded) {
        const std::string out = fmt::format("{}/shards-{}", work, n);
        const UnitTimes u = unit_times(out + ".work/shards");
        std::cout << fmt::format("| `slurm curate --shards {}`{} | {:.2f} | {:.2f} | {:.2f} | {:.2f} | {:.2f} |\n", n,
                                 slurm ? "" : fmt::format(" --local {}", n), c.wall_s, one.wall_s / c.wall_s,
                                 u.first_began - c.started, u.last_done - c.started,
                                 mtime_epoch_s(out + "/index.json") - c.started);
      }
      std::cout << "\n| merge | shards | sequences | wall s | peak RSS MB |\n|---|---|---|---|---|\n";
      std::cout << fmt::format("| {} recordings | {} | {} | {:.2f} | {:.1f} |\n", o->recordings, n_merge, sequences,
                               merge_small.wall_s, merge_small.peak_mb);
      std::cout << fmt::format("| {} recordings | {} | {} | {:.2f} | {:.1f} |\n", o->recordings * o->merge_scale, n_merge,
                               big_sequences, merge_big.wall_s, merge_big.peak_mb);
      std::cout << fmt::format("peak RSS ratio {:.2f} for {:.2f}x the sequences\n\n", merge_big.peak_mb / merge_small.peak_mb,
                               static_cast<double>(big_sequences) / static_cast<double>(std::max<std::int64_t>(1, sequences)));

      // The estimate. Per-row cost: the units' own curation seconds (unit.json; the first, least
      // parallel run, whose units do not share the cores) over the rows the
      // one-process run read from the same recordings; a unit's fixed cost is in it, so it
      // overstates long recordings. Real rows per second (input-formats.md): MPS closed loop 1 kHz +
      // gaze 10 Hz + hands 10 Hz; ADT trajectory and gaze 30 Hz, body 120 Hz, 45 dynamic objects at
      // 30 Hz; HOT3D closed loop 1 kHz, gaze 10 Hz, ~6 objects at 2 x 30 Hz, hands 30 Hz.
      const double unit_seconds = unit_times(fmt::format("{}/shards-{}.work/shards", work, sharded.front().first)).seconds;
      std::int64_t rows = 0;
      {
        std::ifstream log(work + "/one.log");
        std::string line;
        while (std::getline(log, line))
          if (const auto at = line.find("; read: "); at != std::string::npos) {
            std::istringstream kv(line.substr(at + 8));
            std::string item;
            while (kv >> item)
              if (const auto eq = item.find('='); eq != std::string::npos) rows += std::stoll(item.substr(eq + 1));
          }
      }
      if (rows == 0) throw std::runtime_error("bench shards: no `read:` line in " + work + "/one.log");
      const double s_per_row = unit_seconds / static_cast<double>(rows);
      struct Corpus {
        const char* name;
        int recordings;
        double hours, rows_per_s;
      };
      // Counts: the paper §4 (HOT3D 198 Aria recordings, ADT 72 videos), HD-EPIC 156 videos, 41 h.
      // The ADT and HOT3D lengths (2 min each) are assumptions.
      const Corpus corpora[] = {{"HD-EPIC", 156, 41.0, 1020}, {"ADT", 72, 72 * 2 / 60.0, 30 + 30 + 120 + 45 * 30},
                                {"HOT3D Aria", 198, 198 * 2 / 60.0, 1000 + 10 + 6 * 60 + 30}};
      const int nodes = 100;
      std::cout << fmt::format("per-row cost {:.2f} µs ({:.1f} unit seconds over {} rows)\n\n", s_per_row * 1e6,
                               unit_seconds, rows);
      std::cout << "| corpus | recordings | hours | rows/s | curation CPU s | per recording s |\n|---|---|---|---|---|---|\n";
      double total_cpu = 0, longest = 0;
      int units = 0;
      for (const auto& c : corpora) {
        const double cpu = c.hours * 3600 * c.rows_per_s * s_per_row;
        total_cpu += cpu;
        longest = std::max(longest, cpu / c.recordings);
        units += c.recordings;
        std::cout << fmt::format("| {} | {} | {:.1f} | {:.0f} | {:.0f} | {:.2f} |\n", c.name, c.recordings, c.hours,
                                 c.rows_per_s, cpu, cpu / c.recordings);
      }
      const double paper_sequences = 23728 - 2637 - 130;  // Table 1 without MoGaze and GIMO
      const double merge_s = merge_big.wall_s / static_cast<double>(std::max<std::int64_t>(1, big_sequences)) * paper_sequences;
      const double array_overhead = sharded.front().second.wall_s - one.wall_s;  // submit, schedule, poll, merge job
      const double curation = std::max(longest, total_cpu / nodes);
      std::cout << fmt::format(
          "\nestimate on {} nodes ({} units, one task per node at a time): curation {:.1f} s (CPU {:.0f} s / {} nodes, "
          "or the mean longest unit {:.1f} s) + array overhead {:.1f} s (--shards {} minus one curate, measured here) + "
          "merge {:.0f} s ({:.0f} sequences at the measured rate) = about {:.0f} s\n",
          nodes, units, curation, total_cpu, nodes, longest, array_overhead, sharded.front().first, merge_s,
          paper_sequences, curation + std::max(0.0, array_overhead) + merge_s);
      rc = kOk;
    } catch (const ConfigError& e) {
      spdlog::error("{}", e.what());
      rc = kUsage;
    } catch (const std::exception& e) {
      spdlog::error("{}", e.what());
      rc = kSoftware;
    }
  });
}

}  // namespace pr::cli
