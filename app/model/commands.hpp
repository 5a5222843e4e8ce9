#pragma once
#include <CLI/CLI.hpp>

namespace pr::model_cli {

void add_bench_features(CLI::App& bench, int& rc);
void add_bench_model(CLI::App& bench, int& rc);
void add_train(CLI::App& app, int& rc);
void add_release(CLI::App& app, int& rc);
void add_generate(CLI::App& app, int& rc);

}  // namespace pr::model_cli
