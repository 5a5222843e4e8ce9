// primereach run | nodes — built into both binaries: primereach-model runs the graphs that use
// nodes needing libtorch (the generator), and lists them.
#include <algorithm>
#include <fmt/format.h>
#include <iostream>
#include <spdlog/spdlog.h>

#include "app/cli.hpp"
#include "app/run_cmd.hpp"
#include "graphs/graph_dot.hpp"
#include "graphs/registry.hpp"
#include "graphs/runner.hpp"
#include "nodes/io/csv.hpp"

namespace pr::cli {

int report_run(const RunStats& s, bool errors_fail) {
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
  if (s.fatal_errors) return kSoftware;
  if (errors_fail && s.errors) {
    spdlog::error("run: exit {}: {} input error(s), each named above; everything else was written", kDataErr,
                  s.errors);
    return kDataErr;
  }
  return kOk;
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

CLI::Option* add_print_graph(CLI::App* cmd, std::string& how) {
  return cmd->add_flag("--print-graph{line}", how,
                       "print the graph and exit: its line, or with --print-graph=dot its Graphviz dot");
}

void print_graph(const GraphSpec& spec, const std::string& how) {
  if (how == "line") std::cout << spec.to_line() << "\n";
  else if (how == "dot") std::cout << to_dot(spec);
  else throw ConfigError(fmt::format("--print-graph={}: give line (the default) or dot", how));
}

int run_spec(const GraphSpec& spec, const RunOptions& opt, bool errors_fail) {
  try {
    return report_run(run_graph(spec, opt), errors_fail);
  } catch (const ConfigError& e) {
    spdlog::error("{}", e.what());
    return kUsage;
  } catch (const DataError& e) {
    spdlog::error("{}", e.what());
    return kDataErr;
  }
}

void add_run(CLI::App& app, int& rc) {
  auto* cmd = app.add_subcommand("run", "run a graph: a line \"reader path=... ! node k=v ! ...\" or -f GRAPH_FILE");
  auto line = std::make_shared<std::string>();
  auto file = std::make_shared<std::string>();
  auto threads = std::make_shared<int>(0);
  auto sequential = std::make_shared<bool>(false);
  auto* line_opt = cmd->add_option("graph", *line, "the graph (chains, NAME: labels, NAME. branches and joins)");
  cmd->add_option("-f,--file", *file, "read the graph from a file ('!' at a line's end continues it, '#' comments)")
      ->excludes(line_opt);
  cmd->add_option("--threads", *threads, "worker threads (0 = all cores)");
  cmd->add_flag("--sequential", *sequential, "run on one thread without the flow graph");
  auto profile = std::make_shared<bool>(false);
  auto in_flight = std::make_shared<std::size_t>(RunOptions{}.in_flight_per_file);
  cmd->add_flag("--profile", *profile, "print the seconds of work spent in each stage");
  cmd->add_option("--in-flight", *in_flight, "chunks or batches of one file alive in the graph at once")
      ->capture_default_str();
  auto print = std::make_shared<std::string>();
  add_print_graph(cmd, *print);
  cmd->callback([line, file, threads, sequential, profile, in_flight, print, &rc] {
    try {
      if (line->empty() && file->empty()) throw ConfigError("run: give a graph line or -f GRAPH_FILE");
      const GraphSpec spec = file->empty() ? parse_graph_line(*line) : parse_graph_file(*file);
      if (!print->empty()) {
        print_graph(spec, *print);
        rc = kOk;
        return;
      }
      RunOptions opt;
      opt.profile = *profile;
      opt.in_flight_per_file = *in_flight;
      opt.threads = *threads;
      opt.sequential = *sequential;
      opt.progress_interval_s = 2.0;
      rc = run_spec(spec, opt, true);
    } catch (const ConfigError& e) {
      spdlog::error("{}", e.what());
      rc = kUsage;
    } catch (const DataError& e) {
      spdlog::error("{}", e.what());
      rc = kDataErr;
    }
  });
}

namespace {

/// "default — meaning" → {default, meaning}; "required — x" → {"(required)", x}.
std::pair<std::string, std::string> split_param_doc(const std::string& doc) {
  const std::string dash = " — ";
  const std::size_t at = doc.find(dash);
  std::string def = at == std::string::npos ? doc : doc.substr(0, at);
  std::string meaning = at == std::string::npos ? "" : doc.substr(at + dash.size());
  if (def == "required") def = "(required)";
  return {def, meaning};
}

std::string placement_text(const NodeDoc& d) {
  if (d.kind == "reader") return "source: one stream per recording";
  if (d.kind == "source") return "source: the streams it receives";
  return d.placement == Placement::kShared ? "shared: one instance after all streams merge"
                                           : "per stream: one instance per recording chain";
}

std::string groups_text(const std::vector<KindSet>& groups) {
  std::string s;
  for (const auto& g : groups) s += (s.empty() ? "" : "; ") + kinds_text(g, " or ");
  return s;
}

void print_node(const NodeDoc& d, bool full) {
  std::string o = fmt::format("{} ({})\n  {}\n", d.name, d.kind, d.summary);
  o += fmt::format("  placement: {}\n", placement_text(d));
  const Ports& p = d.ports;
  if (!p.known) {
    o += "  ports:     unchecked (no port info: anything in, anything out)\n";
  } else if (p.source) {
    o += fmt::format("  emits:     {}\n", kinds_text(p.emits));
  } else {
    o += fmt::format("  needs:     {}\n", p.needs.empty() ? "nothing" : groups_text(p.needs));
    for (const auto& [g, why] : p.wants) o += fmt::format("  wants:     {} (without it: {})\n", kinds_text(g, " or "), why);
    o += fmt::format("  adds:      {}\n", p.adds.empty() ? "nothing" : kinds_text(p.adds));
    o += fmt::format("  forwards:  {}\n", !p.forwards      ? "nothing (the end of a graph)"
                                          : p.drops.empty() ? "everything it receives"
                                                            : "everything it receives but " + kinds_text(p.drops));
  }
  if (full || !p.known) {
    if (!d.inputs.empty()) o += fmt::format("  in:        {}\n", d.inputs);
    if (!d.outputs.empty()) o += fmt::format("  out:       {}\n", d.outputs);
  }
  if (!d.params.empty()) {
    o += "  parameters:\n";
    std::size_t wn = 0, wd = 0;
    for (const auto& [k, v] : d.params) {
      wn = std::max(wn, k.size());
      wd = std::max(wd, split_param_doc(v).first.size());
    }
    wd = std::min<std::size_t>(wd, 24);
    for (const auto& [k, v] : d.params) {
      const auto [def, meaning] = split_param_doc(v);
      std::string line = def.size() <= wd || meaning.empty()
                             ? fmt::format("    {:<{}}  {:<{}}  {}", k, wn, def, wd, meaning)
                             : fmt::format("    {:<{}}  {}\n    {:<{}}  {:<{}}  {}", k, wn, def, "", wn, "", wd, meaning);
      while (!line.empty() && line.back() == ' ') line.pop_back();
      o += line + "\n";
    }
  }
  if (!d.example.empty()) o += fmt::format("  example:   {}\n", d.example);
  std::cout << o;
}

}  // namespace

void add_nodes(CLI::App& app, int& rc) {
  auto* cmd = app.add_subcommand("nodes", "list every node with its ports and parameters; `nodes NAME`: one node");
  auto name = std::make_shared<std::string>();
  cmd->add_option("name", *name, "one node, with its free-text inputs and outputs too");
  cmd->callback([name, &rc] {
    try {
      const Registry& reg = Registry::instance();
      if (!name->empty()) {
        const NodeDoc* d = reg.doc(*name);
        if (!d) {
          std::string known;
          for (const auto& x : reg.docs()) known += (known.empty() ? "" : ", ") + x.name;
          throw ConfigError(fmt::format("no node '{}' (known: {})", *name, known));
        }
        print_node(*d, true);
      } else {
        for (const auto& d : reg.docs()) {
          print_node(d, false);
          std::cout << "\n";
        }
        std::cout << "`primereach nodes NAME` shows one node with its free-text inputs and outputs; "
                     "`primereach graph --dot LINE` draws a graph.\n";
      }
      rc = kOk;
    } catch (const ConfigError& e) {
      spdlog::error("nodes: {}", e.what());
      rc = kUsage;
    }
  });
}

}  // namespace pr::cli
