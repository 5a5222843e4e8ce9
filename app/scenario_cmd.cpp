// primereach scenario — writes a generated recording (ADT, HOT3D or BVH layout) with its ground truth.
#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "app/cli.hpp"
#include "nodes/sim/scenario.hpp"

namespace pr::cli {

void add_recording_situations(CLI::App* cmd, sim::ScenarioOptions& o) {
  cmd->add_option("--hover", o.hover_fraction, "fraction of puts that stop 6 cm above the place before the set-down")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  cmd->add_option("--regrasp", o.regrasp_fraction,
                  "fraction of tasks where the hand lets go and regrasps the resting object within a second")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  cmd->add_option("--early-glance", o.early_glance_fraction,
                  "fraction of tasks with a glance at the future place before the lift (half of those puts unprimed)")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  cmd->add_flag("--shelves", o.shelves,
                "every third table a shelf unit: places on a high board (1.25 m) and a low one (0.38 m)");
}

void add_scenario(CLI::App& app, int& rc) {
  auto* cmd = app.add_subcommand(
      "scenario",
      "generate a recording with known pick/put and prime times: an ADT folder (default, + ground_truth.json), "
      "a HOT3D folder (--as hot3d: Z-up MPS world, time-code ground truth, MANO wrists, object_library inside; "
      "curate --format hot3d) or one BVH file of the body (--as bvh, --out X/rec.bvh; curate --format bvh)");
  auto o = std::make_shared<sim::ScenarioOptions>();
  auto rows = std::make_shared<std::string>("always");
  auto jitter_mm = std::make_shared<double>(0.0);
  auto layout = std::make_shared<std::string>("adt");
  cmd->add_option("--out", o->out_dir, "recording folder to write (--as bvh: the .bvh file)")->required();
  cmd->add_option("--as", *layout,
                  "layout: adt (ADT ground-truth folder, Y up), hot3d (HOT3D Aria folder, Z up, no body; "
                  "ground_truth.json in its Z-up frame) or bvh (the body's 22 joints only, no gaze or objects)")
      ->check(CLI::IsMember({"adt", "hot3d", "bvh"}))
      ->capture_default_str();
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
  add_recording_situations(cmd, *o);
  cmd->add_option("--jitter-mm", *jitter_mm, "object-pose tracker noise, millimetres (every row)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->add_option("--jitter-deg", o->jitter_deg, "object-pose tracker noise, degrees (every row)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  cmd->callback([o, rows, jitter_mm, layout, &rc] {
    o->object_rows_always = *rows == "always";
    o->layout = sim::parse_layout(*layout);
    o->jitter_m = *jitter_mm * 1e-3;
    try {
      auto s = sim::write_scenario(*o);
      int primed = 0;
      for (const auto& e : s.events) primed += e.primed;
      if (o->layout == sim::ScenarioLayout::kBvh)
        spdlog::info("scenario {} (bvh): {:.0f} s, {} body frames at {} Hz, {} pick/put events in the scene (no gaze)",
                     o->out_dir, o->duration_s, s.body_frames, o->body_hz, s.events.size());
      else
        spdlog::info("scenario {}{}: {:.0f} s, {} objects, {} frames, {} gaze samples, {} {}, {} object rows, "
                     "{} events ({} primed)",
                     o->out_dir, o->layout == sim::ScenarioLayout::kAdt ? "" : " (hot3d)", o->duration_s, o->objects,
                     s.frames, s.gaze_samples, s.body_frames,
                     o->layout == sim::ScenarioLayout::kAdt ? "body frames" : "hand frames", s.object_rows,
                     s.events.size(), primed);
      rc = kOk;
    } catch (const std::exception& e) {
      spdlog::error("scenario: {}", e.what());
      rc = kSoftware;
    }
  });
}


}  // namespace pr::cli
