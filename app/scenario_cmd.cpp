// primereach scenario — writes a generated recording (ADT format) with its ground truth.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "app/cli.hpp"
#include "nodes/sim/scenario.hpp"

namespace pr::cli {

void add_scenario(CLI::App& app, int& rc) {
  auto* cmd = app.add_subcommand("scenario", "generate a recording (ADT format) with known pick/put and prime times");
  auto o = std::make_shared<sim::ScenarioOptions>();
  auto rows = std::make_shared<std::string>("always");
  cmd->add_option("--out", o->out_dir, "recording folder to write")->required();
  cmd->add_option("--duration", o->duration_s, "seconds")->capture_default_str();
  cmd->add_option("--objects", o->objects, "number of objects")->capture_default_str();
  cmd->add_option("--seed", o->seed, "random seed")->capture_default_str();
  cmd->add_option("--traj-hz", o->traj_hz, "trajectory and object rate")->capture_default_str();
  cmd->add_option("--gaze-hz", o->gaze_hz, "eye gaze rate")->capture_default_str();
  cmd->add_option("--body-hz", o->body_hz, "body (skeleton) rate")->capture_default_str();
  cmd->add_option("--object-rows", *rows, "always (every frame, as ADT) or motion (only while moving)")
      ->check(CLI::IsMember({"always", "motion"}))
      ->capture_default_str();
  cmd->add_option("--unprimed", o->unprimed_fraction, "fraction of events never looked at")->capture_default_str();
  cmd->add_option("--near-in", o->near_in_fraction, "fraction primed by a 2-4 cm near miss")->capture_default_str();
  cmd->add_option("--near-out", o->near_out_fraction, "fraction with an 8-12 cm miss only")->capture_default_str();
  cmd->callback([o, rows, &rc] {
    o->object_rows_always = *rows == "always";
    try {
      auto s = sim::write_scenario(*o);
      int primed = 0;
      for (const auto& e : s.events) primed += e.primed;
      spdlog::info("scenario {}: {:.0f} s, {} objects, {} frames, {} gaze samples, {} body frames, {} object rows, "
                   "{} events ({} primed)",
                   o->out_dir, o->duration_s, o->objects, s.frames, s.gaze_samples, s.body_frames, s.object_rows,
                   s.events.size(), primed);
      rc = kOk;
    } catch (const std::exception& e) {
      spdlog::error("scenario: {}", e.what());
      rc = kSoftware;
    }
  });
}


}  // namespace pr::cli
