#pragma once
// Generated recordings for graph tests, made once per test binary and shared.
#include <string>

#include "nodes/sim/scenario.hpp"

namespace pr::test {

/// A generated recording at temp/<name> (made on first use).
std::string scenario(const std::string& name, double seconds, int objects, std::uint64_t seed);
/// The same with every option given (out_dir is set here), in options.layout: a folder
/// temp/<name>/<name> (adt, hot3d) or the file temp/<name>/<name>.bvh (bvh), which is returned.
std::string scenario(const std::string& name, sim::ScenarioOptions options);
/// The same inside `folder` (kept; recordings of any layouts can sit side by side there):
/// folder/<name> or folder/<name>.bvh.
std::string scenario_in(const std::string& folder, const std::string& name, sim::ScenarioOptions options);

/// Every file under `dir`, relative path → bytes.
std::map<std::string, std::string> folder_contents(const std::string& dir);

/// Fails the test unless the two folders hold the same files with the same bytes.
void expect_same_folder(const std::string& expected, const std::string& actual);

/// Runs the primereach binary with `args`; returns its exit code. Output goes to `log`.
int run_binary(const std::string& args, const std::string& log);

}  // namespace pr::test
