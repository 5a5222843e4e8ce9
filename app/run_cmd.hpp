#pragma once
// Running a graph from the command line (primereach curate, run; primereach-model run).
#include <string>

#include "graphs/graph_spec.hpp"
#include "graphs/runner.hpp"

namespace pr::cli {

/// Runs the graph and logs its statistics; returns the exit code (64 for a bad graph, 65 for
/// unusable input, 70 when a fatal error was reported).
int run_spec(const GraphSpec& spec, const RunOptions& options);

/// True when a graph line uses a node that only primereach-model has (the generator).
bool graph_needs_model(const std::string& line);

}  // namespace pr::cli
