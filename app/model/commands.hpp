#pragma once
#include <CLI/CLI.hpp>

namespace pr::model_cli {

void add_bench_features(CLI::App& bench, int& rc);

}  // namespace pr::model_cli
