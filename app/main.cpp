// primereach — curate gaze-primed pick/put motion from egocentric recordings.
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <string>
#include <unistd.h>
#include <spdlog/sinks/stdout_color_sinks.h>
#include <spdlog/spdlog.h>

#include "app/cli.hpp"
#include "app/run_cmd.hpp"

namespace {

// Commands that need libtorch live in primereach-model, next to this binary: training,
// generation, their benchmarks, graphs with a generator node (run, live --checkpoint), and the node
// list (which has it).
bool is_model_command(int argc, char** argv) {
  if (argc < 2) return false;
  const std::string a = argv[1];
  if (a == "train" || a == "release" || a == "generate" || a == "nodes") return true;
  if (a == "live")
    for (int i = 2; i < argc; ++i)
      if (std::strcmp(argv[i], "--checkpoint") == 0 || std::strncmp(argv[i], "--checkpoint=", 13) == 0) return true;
  if (a == "run")
    for (int i = 2; i < argc; ++i)
      if (pr::cli::graph_needs_model(argv[i])) return true;
  return a == "bench" && argc >= 3 && (std::strcmp(argv[2], "model") == 0 || std::strcmp(argv[2], "features") == 0);
}

int run_model_binary(char** argv) {
  std::error_code ec;
  const auto self = std::filesystem::read_symlink("/proc/self/exe", ec);
  const std::string model = (ec ? std::filesystem::path(argv[0]).parent_path() : self.parent_path()) / "primereach-model";
  execv(model.c_str(), argv);
  std::fprintf(stderr, "primereach: cannot run %s (%s); build it with the model library\n", model.c_str(),
               std::strerror(errno));
  return 70;
}

}  // namespace

int main(int argc, char** argv) {
  // A file over RLIMIT_FSIZE then fails its write with EFBIG, which names the file and exits 70 with
  // nothing half-written, instead of SIGXFSZ killing the process silently (kept across exec).
  std::signal(SIGXFSZ, SIG_IGN);
  if (is_model_command(argc, argv)) return run_model_binary(argv);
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
  pr::cli::add_graph(app, rc);
  pr::cli::add_scenario(app, rc);
  pr::cli::add_demo(app, rc);
  pr::cli::add_bench(app, rc);
  pr::cli::add_doctor(app, rc);
  pr::cli::add_motion_commands(app, rc);
  pr::cli::add_evaluate(app, rc);
  pr::cli::add_replay(app, rc);
  pr::cli::add_live(app, rc);
  pr::cli::add_shard_commands(app, rc);
  pr::cli::add_slurm(app, rc);
  pr::cli::add_corpus(app, rc);
  pr::cli::add_view(app, rc);
  pr::cli::add_render(app, rc);
  pr::cli::add_keys(app, rc);
  // Served by primereach-model (main hands them over before parsing); listed so --help shows them.
  app.add_subcommand("train", "train the diffusion model: text pretraining, fine-tuning with conditions (primereach-model)")
      ->allow_extras();
  app.add_subcommand("release", "a checkpoint's EMA weights and provenance without optimiser state, to publish "
                                "(primereach-model)")
      ->allow_extras();
  app.add_subcommand("generate", "generate the test split of a curated dataset from a checkpoint (primereach-model)")
      ->allow_extras();
  auto* bench = app.get_subcommand("bench");
  bench->add_subcommand("model", "denoiser speed: forward, guided sample, DNO iteration (primereach-model)")->allow_extras();
  bench->add_subcommand("features", "joints <-> features throughput (primereach-model)")->allow_extras();
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    int code = app.exit(e);
    return code == 0 ? 0 : pr::cli::kUsage;
  }
  return rc;
}
