// primereach-model — the commands that need libtorch (started by `primereach` for them).
#include <csignal>
#include <CLI/CLI.hpp>
#include <cstdlib>
#include <limits>
#include <malloc.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "app/cli.hpp"
#include "app/model/commands.hpp"
#include "model/fast_ops.hpp"
#include "nodes/generator.hpp"

int main(int argc, char** argv) {
  std::signal(SIGXFSZ, SIG_IGN);  // over RLIMIT_FSIZE a write fails (EFBIG) and is reported, as in primereach
  // Keep freed tensor memory in the heap: glibc otherwise maps and unmaps every large tensor, and
  // the page faults cost more than the arithmetic at the small model size (up to 4x for linear).
  // The trim threshold is glibc's largest (2 GiB): a reference-size training step (batch 64 × 196)
  // peaks at 9 GB and frees most of it at its end; at 512 MB the next step faulted it all back in
  // (clear_page was 8 % of its profile) and took 1.23x as long (docs/benchmarks.md).
  mallopt(M_MMAP_THRESHOLD, 256 << 20);
  mallopt(M_TRIM_THRESHOLD, std::numeric_limits<int>::max());
  auto logger = spdlog::stderr_color_mt("primereach");
  spdlog::set_default_logger(logger);
  spdlog::set_pattern("%^[%l]%$ %v");
  if (const char* lvl = std::getenv("PRIMEREACH_LOG")) spdlog::set_level(spdlog::level::from_str(lvl));
  try {
    pr::model::matmul_backend();  // reads PRIMEREACH_GEMM now, so that a bad value is a usage error, not an abort later
  } catch (const std::invalid_argument& e) {
    spdlog::error("{}", e.what());
    return pr::cli::kUsage;
  }
  pr::register_generator_node();
  CLI::App app{"primereach (model commands)"};
  app.require_subcommand(1);
  int rc = 0;
  auto* bench = app.add_subcommand("bench", "benchmarks that need libtorch");
  bench->require_subcommand(1);
  pr::model_cli::add_bench_features(*bench, rc);
  pr::model_cli::add_bench_model(*bench, rc);
  pr::model_cli::add_train(app, rc);
  pr::model_cli::add_release(app, rc);
  pr::model_cli::add_generate(app, rc);
  pr::cli::add_run(app, rc);  // graphs with a generator node
  pr::cli::add_nodes(app, rc);
  pr::cli::add_live(app, rc);  // live --checkpoint (a generator in the graph)
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    int code = app.exit(e);
    return code == 0 ? 0 : 64;
  }
  return rc;
}
