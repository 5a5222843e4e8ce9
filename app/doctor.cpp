// primereach doctor — what this machine gives the tool: BLAS speed, cores, the data path.
#include <filesystem>
#include <fmt/format.h>
#include <iostream>
#include <thread>

#include "app/blas_check.hpp"
#include "app/cli.hpp"

namespace pr::cli {

void add_doctor(CLI::App& app, int& rc) {
  auto* cmd = app.add_subcommand("doctor", "check BLAS speed (libtorch), cores and the data path");
  auto data = std::make_shared<std::string>(default_data_dir());
  cmd->add_option("--data", *data, "data path")->capture_default_str();
  cmd->callback([data, &rc] {
    BlasCheck b = warn_if_blas_slow();
    std::cout << fmt::format("cores: {}\n", std::thread::hardware_concurrency());
    std::cout << fmt::format("blas: {} ({:.1f} GFLOP/s float32, one thread){}\n", b.found ? b.library : "not found",
                             b.gflops, b.slow ? " — SLOW: install libopenblas0-openmp" : "");
    const bool has = std::filesystem::exists(*data + "/README.md");
    std::cout << fmt::format("data: {} ({})\n", *data, has ? "present" : "absent: generated recordings only");
    rc = b.found && !b.slow ? kOk : kSoftware;
  });
}

}  // namespace pr::cli
