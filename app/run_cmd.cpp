// primereach run | nodes — built into both binaries: primereach-model runs the graphs that use
// nodes needing libtorch (the generator), and lists them.
#include <algorithm>
#include <fmt/format.h>
#include <iostream>
#include <spdlog/spdlog.h>

#include "app/cli.hpp"
#include "app/run_cmd.hpp"
#include "graphs/registry.hpp"
#include "graphs/runner.hpp"
#include "nodes/io/csv.hpp"

namespace pr::cli {

int report_run(const RunStats& s) {
  if (!s.profile.empty()) {
    std::vector<std::pair<double, std::string>> rows;
    for (const auto& [k, v] : s.profile) rows.push_back({v, k});
    std::sort(rows.rbegin(), rows.rend());
    std::string table = fmt::format("profile (seconds of work per stage; run took {:.2f} s):\n", s.seconds);
    for (const auto& [v, k] : rows) table += fmt::format("  {:>8.3f}  {}\n", v, k);
    std::cerr << table;
  }
  std::string read;
  for (const auto& [k, v] : s.samples) read += fmt::format(" {}={}", k, v);
  spdlog::info("run: {} recordings in {:.2f} s; read:{}", s.recordings, s.seconds, read);
  spdlog::info("run: {} sequences, {} discarded events, {} errors{}", s.sequences, s.discarded, s.errors,
               s.fatal_errors ? fmt::format(" ({} fatal)", s.fatal_errors) : "");
  return s.fatal_errors ? kSoftware : kOk;
}

bool graph_needs_model(const std::string& line) {
  std::size_t begin = 0;
  while (begin <= line.size()) {
    std::size_t end = line.find('!', begin);
    if (end == std::string::npos) end = line.size();
    const std::string element = line.substr(begin, end - begin);
    const std::size_t a = element.find_first_not_of(" \t\n");
    if (a != std::string::npos) {
      const std::size_t b = element.find_first_of(" \t\n", a);
      if (element.substr(a, b == std::string::npos ? std::string::npos : b - a) == "generator") return true;
    }
    begin = end + 1;
  }
  return false;
}

int run_spec(const GraphSpec& spec, const RunOptions& opt) {
  try {
    return report_run(run_graph(spec, opt));
  } catch (const ConfigError& e) {
    spdlog::error("{}", e.what());
    return kUsage;
  } catch (const DataError& e) {
    spdlog::error("{}", e.what());
    return kDataErr;
  }
}

void add_run(CLI::App& app, int& rc) {
  auto* cmd = app.add_subcommand("run", "run a graph line: \"reader path=... ! node k=v ! ...\"");
  auto line = std::make_shared<std::string>();
  auto threads = std::make_shared<int>(0);
  auto sequential = std::make_shared<bool>(false);
  cmd->add_option("graph", *line, "the graph line")->required();
  cmd->add_option("--threads", *threads, "worker threads (0 = all cores)");
  cmd->add_flag("--sequential", *sequential, "run on one thread without the flow graph");
  auto profile = std::make_shared<bool>(false);
  auto in_flight = std::make_shared<std::size_t>(RunOptions{}.in_flight_per_file);
  cmd->add_flag("--profile", *profile, "print the seconds of work spent in each stage");
  cmd->add_option("--in-flight", *in_flight, "chunks or batches of one file alive in the graph at once")
      ->capture_default_str();
  cmd->callback([line, threads, sequential, profile, in_flight, &rc] {
    try {
      RunOptions opt;
      opt.profile = *profile;
      opt.in_flight_per_file = *in_flight;
      opt.threads = *threads;
      opt.sequential = *sequential;
      opt.progress_interval_s = 2.0;
      rc = run_spec(parse_graph_line(*line), opt);
    } catch (const ConfigError& e) {
      spdlog::error("{}", e.what());
      rc = kUsage;
    }
  });
}

void add_nodes(CLI::App& app, int& rc) {
  auto* cmd = app.add_subcommand("nodes", "list every node with its ports and parameters");
  cmd->callback([&rc] {
    for (const auto& d : Registry::instance().docs()) {
      std::cout << fmt::format("{} ({})\n  {}\n  in:  {}\n  out: {}\n", d.name, d.kind, d.summary, d.inputs, d.outputs);
      for (const auto& [k, v] : d.params) std::cout << fmt::format("  {}={}\n", k, v);
      std::cout << "\n";
    }
    rc = kOk;
  });
}

}  // namespace pr::cli
