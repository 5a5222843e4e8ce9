// primereach keys generate DIR [--name NAME] — a CURVE key pair for one end of a ZeroMQ link
// (nodes/io/link_security.hpp): DIR/NAME.key (secret, 0600) and DIR/NAME.pub (to give out).
#include <filesystem>
#include <spdlog/spdlog.h>

#include "app/cli.hpp"
#include "nodes/io/link_security.hpp"
#include "nodes/node.hpp"

namespace pr::cli {

void add_keys(CLI::App& app, int& rc) {
  auto* keys = app.add_subcommand("keys", "CURVE keys for links between machines: keys generate DIR [--name NAME]");
  keys->require_subcommand(1);
  auto* gen = keys->add_subcommand("generate", "write DIR/NAME.key (this end's key pair, keep secret) and DIR/NAME.pub");
  auto dir = std::make_shared<std::string>();
  auto name = std::make_shared<std::string>("primereach");
  auto force = std::make_shared<bool>(false);
  gen->add_option("dir", *dir, "folder to write the keys into")->required();
  gen->add_option("--name", *name, "file name of the pair (a receiver, a sender, a headset)")->capture_default_str();
  gen->add_flag("--force", *force, "replace an existing pair");
  gen->callback([dir, name, force, &rc] {
    rc = report_errors("keys generate", [&] {
      const auto key = std::filesystem::path(*dir) / (*name + ".key");
      if (std::filesystem::exists(key) && !*force)
        throw ConfigError(key.string() + " exists: a new pair would lock out every peer that has its .pub (--force)");
      const auto [secret, pub] = write_curve_keys(*dir, *name, generate_curve_keys());
      spdlog::info("keys: wrote {} (secret: this end only) and {} (public: give it to the other end)", secret, pub);
      return kOk;
    });
  });
}

}  // namespace pr::cli
