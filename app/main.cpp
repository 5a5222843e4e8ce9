// primereach — curate gaze-primed pick/put motion from egocentric recordings.
#include <cstdlib>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "app/cli.hpp"

int main(int argc, char** argv) {
  // Logs go to stderr; data and tables go to files and stdout.
  auto logger = spdlog::stderr_color_mt("primereach");
  spdlog::set_default_logger(logger);
  spdlog::set_pattern("%^[%l]%$ %v");
  if (const char* lvl = std::getenv("PRIMEREACH_LOG")) spdlog::set_level(spdlog::level::from_str(lvl));

  CLI::App app{"primereach: Prime & Reach curation and generation"};
  app.set_version_flag("--version", std::string("primereach 0.1.0"));
  app.require_subcommand(1);
  std::string level;
  app.add_option("--log-level", level, "trace, debug, info, warn, error")
      ->each([](const std::string& l) { spdlog::set_level(spdlog::level::from_str(l)); });
  int rc = pr::cli::kOk;
  pr::cli::add_curate(app, rc);
  pr::cli::add_run(app, rc);
  pr::cli::add_nodes(app, rc);
  pr::cli::add_scenario(app, rc);
  pr::cli::add_demo(app, rc);
  pr::cli::add_bench(app, rc);
  pr::cli::add_doctor(app, rc);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    int code = app.exit(e);
    return code == 0 ? 0 : pr::cli::kUsage;
  }
  return rc;
}
