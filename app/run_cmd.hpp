#pragma once
// Running a graph from the command line (primereach curate, run; primereach-model run).
#include <string>

#include "graphs/graph_spec.hpp"
#include "graphs/runner.hpp"

namespace pr::cli {

/// Runs the graph and logs its statistics; returns the exit code (64 for a bad graph, 65 for
/// unusable input, 70 when a fatal error was reported).
/// Runs the graph and reports it. Exit: 70 when a node failed; with `errors_fail`, 65 when the run
/// went on past named input errors (curate, run: the rest was written); else 0. Shard units and
/// the live service pass false: their errors are in the output, and a Slurm task or a service that
/// stops must not fail for a bad row.
int run_spec(const GraphSpec& spec, const RunOptions& options, bool errors_fail = false);

/// True when a graph line uses a node that only primereach-model has (the generator).
bool graph_needs_model(const std::string& line);

}  // namespace pr::cli
