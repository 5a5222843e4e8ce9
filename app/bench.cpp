// primereach bench curate — throughput and memory of the curation graph on generated recordings.
//
// Each measurement runs in a child process so that its peak memory (getrusage ru_maxrss) is its
// own: the bare run (the same nodes called in a plain loop on one thread, no flow graph), the
// graph on 1 thread and on 2 threads, and the graph on a recording 6x longer (streaming: the
// peak memory must not grow with the length).
#include <chrono>
#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <random>
#include <spdlog/spdlog.h>
#include <sys/resource.h>
#include <sys/wait.h>
#include <unistd.h>

#include "app/cli.hpp"
#include "graphs/graph_spec.hpp"
#include "graphs/runner.hpp"
#include "nodes/algo/intersect.hpp"
#include "nodes/sim/scenario.hpp"

namespace fs = std::filesystem;

namespace pr::cli {
namespace {

struct Measure {
  std::string name;
  double wall_s = 0;
  double peak_mb = 0;
  RunStats stats;
};

std::int64_t sum_of(const std::map<std::string, std::int64_t>& m) {
  std::int64_t n = 0;
  for (const auto& [k, v] : m) n += v;
  return n;
}

// Runs the graph in a child process; the child reports its stats through a pipe.
Measure measure(const std::string& name, const GraphSpec& spec, const RunOptions& opt) {
  int fds[2];
  if (pipe(fds) != 0) throw std::runtime_error("pipe failed");
  pid_t pid = fork();
  if (pid == 0) {
    close(fds[0]);
    spdlog::set_level(spdlog::level::warn);
    RunStats s = run_graph(spec, opt);
    nlohmann::json j = {{"seconds", s.seconds}, {"samples", s.samples}, {"sequences", s.sequences},
                        {"discarded", s.discarded}, {"errors", s.errors}};
    std::string text = j.dump();
    if (write(fds[1], text.data(), text.size()) < 0) _exit(2);
    _exit(0);
  }
  close(fds[1]);
  std::string text;
  char buf[4096];
  for (ssize_t n; (n = read(fds[0], buf, sizeof buf)) > 0;) text.append(buf, static_cast<std::size_t>(n));
  close(fds[0]);
  int status = 0;
  rusage ru{};
  wait4(pid, &status, 0, &ru);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) throw std::runtime_error(name + ": benchmark child failed");
  auto j = nlohmann::json::parse(text);
  Measure m;
  m.name = name;
  m.stats.seconds = j["seconds"];
  m.stats.samples = j["samples"].get<std::map<std::string, std::int64_t>>();
  m.stats.sequences = j["sequences"];
  m.stats.discarded = j["discarded"];
  m.stats.errors = j["errors"];
  m.wall_s = m.stats.seconds;
  m.peak_mb = static_cast<double>(ru.ru_maxrss) / 1024.0;
  return m;
}

std::string recording(const std::string& cache, double minutes, int objects) {
  const std::string dir = fmt::format("{}/scene-{}min-{}obj", cache, minutes, objects);
  if (fs::exists(dir + "/ground_truth.json")) return dir;
  spdlog::info("bench: generating a {}-minute recording with {} objects in {}", minutes, objects, dir);
  sim::ScenarioOptions o;
  o.out_dir = dir;
  o.duration_s = minutes * 60;
  o.objects = objects;
  o.seed = 2026;
  sim::write_scenario(o);
  return dir;
}

std::uint64_t folder_bytes(const std::string& dir) {
  std::uint64_t n = 0;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.is_regular_file()) n += e.file_size();
  return n;
}

// The innermost work on its own: project a gaze sample (pose · CPF · direction) and test the ray
// against 50 object boxes (slab test + near miss), in a plain loop.
double reference_loop_rate(int objects) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<Target> boxes;
  for (int i = 0; i < objects; ++i) {
    Vec3 c(3 * u(rng), 0.8 + 0.2 * u(rng), 3 * u(rng));
    boxes.push_back(Target::box(c - Vec3::Constant(0.05), c + Vec3::Constant(0.05)));
  }
  const int n = 200000;
  std::vector<Pose> poses(n);
  std::vector<Vec3> dirs(n);
  for (int i = 0; i < n; ++i) {
    poses[i] = {Vec3(u(rng), 1.6, u(rng)), Quat(Eigen::AngleAxisd(3 * u(rng), Vec3::UnitY()))};
    dirs[i] = Vec3(0.3 * u(rng), -0.5 + 0.3 * u(rng), 1).normalized();
  }
  const Pose cpf{Vec3(0.005, -0.05, -0.05), Quat(0.663401, 0.209687, -0.244742, 0.675301).normalized()};
  std::int64_t hits = 0;
  auto t0 = std::chrono::steady_clock::now();
  for (int i = 0; i < n; ++i) {
    const Pose w = poses[i] * cpf;
    const Vec3 o = w.t, d = (w.q * dirs[i]).normalized();
    for (const auto& b : boxes) hits += intersect(o, d, b).primed();
  }
  double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  if (hits < 0) std::cout << "";  // keep the loop
  return n / s;
}

}  // namespace

void add_bench(CLI::App& app, int& rc) {
  auto* bench = app.add_subcommand("bench", "benchmarks (curate, live, shards; model and features run in primereach-model)");
  bench->require_subcommand(1);
  add_bench_live(*bench, rc);
  add_bench_shards(*bench, rc);
  auto* cmd = bench->add_subcommand("curate", "throughput and peak memory of the curation graph");
  struct Opts {
    double minutes = 30, long_minutes = 180;
    int objects = 50, repeats = 3;
    std::string cache = "runs/bench-cache", json;
  };
  auto o = std::make_shared<Opts>();
  cmd->add_option("--minutes", o->minutes, "length of the benchmark recording")->capture_default_str();
  cmd->add_option("--objects", o->objects, "objects in the scene")->capture_default_str();
  cmd->add_option("--long-minutes", o->long_minutes, "length of the memory-comparison recording (0: skip)")
      ->capture_default_str();
  cmd->add_option("--repeats", o->repeats, "runs per configuration (fastest for speed, largest peak for memory)")
      ->capture_default_str();
  cmd->add_option("--cache", o->cache, "where generated recordings are kept")->capture_default_str();
  cmd->add_option("--json", o->json, "also write the figures as JSON");
  cmd->callback([o, &rc] {
    try {
      fs::create_directories(o->cache);
      const std::string rec = recording(o->cache, o->minutes, o->objects);
      const std::string out = o->cache + "/bench-out";
      auto spec = parse_graph_line(fmt::format(
          "adt_reader path={} ! gaze_projector ! in_hand_detector ! prime_detector ! sequence_cutter ! "
          "dataset_writer out={} print=false",
          rec, out));
      // The fastest of the repeats counts for speed; the largest peak for memory (worst case).
      auto best = [&](const std::string& name, const GraphSpec& g, const RunOptions& opt) {
        Measure m;
        double peak = 0;
        for (int r = 0; r < std::max(1, o->repeats); ++r) {
          Measure x = measure(name, g, opt);
          peak = std::max(peak, x.peak_mb);
          if (r == 0 || x.wall_s < m.wall_s) m = x;
        }
        m.peak_mb = peak;
        return m;
      };
      RunOptions bare_opt, one, two;
      bare_opt.sequential = true;
      one.threads = 1;
      two.threads = 2;
      std::vector<Measure> ms = {best("bare loop (no graph), 1 thread", spec, bare_opt),
                                 best("graph, 1 thread", spec, one), best("graph, 2 threads", spec, two)};
      Measure long_run;
      std::string long_rec;
      if (o->long_minutes > 0) {
        long_rec = recording(o->cache, o->long_minutes, o->objects);
        auto long_spec = parse_graph_line(fmt::format(
            "adt_reader path={} ! gaze_projector ! in_hand_detector ! prime_detector ! sequence_cutter ! "
            "dataset_writer out={}-long print=false",
            long_rec, out));
        long_run = best(fmt::format("graph, 2 threads, {:.0f}-min recording", o->long_minutes), long_spec, two);
      }
      const auto& s = ms[0].stats.samples;
      auto get = [&](const char* k) { return s.count(k) ? s.at(k) : 0; };
      const std::int64_t gaze = get("gaze_sample"), samples = sum_of(s);
      const std::int64_t events = ms[0].stats.sequences + ms[0].stats.discarded;
      const double mb = folder_bytes(rec) / 1e6;
      std::cout << fmt::format(
          "bench curate: {:.0f}-minute generated ADT recording, {} objects: {} gaze frames, {:.2f} M samples "
          "({} object rows, {} body frames, {} poses), {} events, {:.0f} MB on disk\n\n",
          o->minutes, o->objects, gaze, samples / 1e6, get("object_state"), get("body"), get("pose"), events, mb);
      std::cout << fmt::format("| {:<34} | {:>7} | {:>13} | {:>11} | {:>8} | {:>6} | {:>11} |\n", "run", "wall s",
                               "gaze frames/s", "samples/s", "events/s", "MB/s", "peak RSS MB");
      std::cout << "|------------------------------------|---------|---------------|-------------|----------|--------|-------------|\n";
      auto row = [&](const Measure& m, std::int64_t g, std::int64_t n, std::int64_t ev, double size) {
        std::cout << fmt::format("| {:<34} | {:>7.2f} | {:>13.0f} | {:>11.0f} | {:>8.0f} | {:>6.0f} | {:>11.1f} |\n", m.name,
                                 m.wall_s, g / m.wall_s, n / m.wall_s, ev / m.wall_s, size / m.wall_s, m.peak_mb);
      };
      for (const auto& m : ms) row(m, gaze, samples, events, mb);
      if (o->long_minutes > 0) {
        const auto& ls = long_run.stats.samples;
        row(long_run, ls.count("gaze_sample") ? ls.at("gaze_sample") : 0, sum_of(ls),
            long_run.stats.sequences + long_run.stats.discarded, folder_bytes(long_rec) / 1e6);
      }
      const double overhead = ms[1].wall_s / ms[0].wall_s, speedup = ms[1].wall_s / ms[2].wall_s;
      const double ref = reference_loop_rate(o->objects);
      std::cout << fmt::format("\ngraph overhead (graph 1 thread / bare loop): {:.2f}x (target <= 2)\n", overhead);
      std::cout << fmt::format("speed-up 2 threads vs 1: {:.2f}x (target >= 1.8)\n", speedup);
      std::cout << fmt::format("gaze frames/s per core through the whole graph: {:.0f}\n", gaze / ms[1].wall_s);
      std::cout << fmt::format("reference: projection + 50-box slab/near-miss test per gaze frame, plain loop: {:.2f} M "
                               "frames/s per core\n",
                               ref / 1e6);
      if (o->long_minutes > 0)
        std::cout << fmt::format("peak memory (largest of the repeats, 2 threads): {:.0f}-minute recording {:.1f} MB, "
                                 "{:.0f}-minute recording {:.1f} MB (ratio {:.2f})\n",
                                 o->minutes, ms[2].peak_mb, o->long_minutes, long_run.peak_mb, long_run.peak_mb / ms[2].peak_mb);
      if (!o->json.empty()) {
        nlohmann::ordered_json j;
        j["recording"] = {{"minutes", o->minutes}, {"objects", o->objects}, {"gaze_frames", gaze},
                          {"samples", samples}, {"events", events}, {"megabytes", mb}};
        for (const auto& m : ms)
          j["runs"].push_back({{"name", m.name}, {"wall_s", m.wall_s}, {"gaze_frames_per_s", gaze / m.wall_s},
                               {"samples_per_s", samples / m.wall_s}, {"events_per_s", events / m.wall_s},
                               {"peak_mb", m.peak_mb}});
        j["graph_overhead"] = overhead;
        j["speedup_2_threads"] = speedup;
        j["reference_loop_frames_per_s"] = ref;
        if (o->long_minutes > 0) j["long"] = {{"minutes", o->long_minutes}, {"wall_s", long_run.wall_s}, {"peak_mb", long_run.peak_mb}};
        std::ofstream(o->json) << j.dump(2) << "\n";
      }
      rc = kOk;
    } catch (const std::exception& e) {
      spdlog::error("bench: {}", e.what());
      rc = kSoftware;
    }
  });
}

}  // namespace pr::cli
