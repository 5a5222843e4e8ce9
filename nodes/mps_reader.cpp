#include "nodes/mps_reader.hpp"

#include <filesystem>
#include <fmt/format.h>

#include "nodes/algo/aria.hpp"
#include "nodes/readers/aria_csv.hpp"
#include "nodes/readers/paths.hpp"

namespace fs = std::filesystem;

namespace pr {

std::vector<Recording> open_mps(const Params& p) {
  const auto paths = p.list("path");
  const std::string gaze_opt = p.str("gaze");
  const std::string traj_opt = p.str("trajectory");
  const bool hands = p.flag("hands", true);
  const std::string dataset = p.str("dataset", "mps");
  p.check_all_used("mps_reader");
  if (paths.empty()) throw ConfigError("mps_reader: path= is required");

  std::vector<Recording> out;
  for (const auto& dir : paths) {
    if (!fs::is_directory(dir)) throw ConfigError(fmt::format("mps_reader: {} is not a folder", dir));
    Recording rec;
    rec.info.dataset = dataset;
    rec.info.recording = recording_name(dir);
    rec.info.source = dir;
    rec.info.world_up = 'z';
    rec.info.device_T_gaze = aria::default_device_T_cpf();

    std::string traj = traj_opt.empty() ? first_existing(dir, {"trajectory/closed_loop_trajectory.csv",
                                                               "slam/closed_loop_trajectory.csv",
                                                               "closed_loop_trajectory.csv"})
                                        : resolve(dir, traj_opt);
    std::string gaze = gaze_opt.empty() ? first_existing(dir, {"eye_gaze/personalized_eye_gaze.csv",
                                                               "eye_gaze/general_eye_gaze.csv",
                                                               "eye_gaze/generalized_eye_gaze.csv",
                                                               "eye_gaze/eyegaze.csv"})
                                        : resolve(dir, gaze_opt);
    std::string notes = "T_device_cpf: Gen1 CAD default";
    if (!traj.empty()) {
      rec.sources.push_back(open_closed_loop_trajectory(traj));
      rec.info.has_pose = true;
    } else {
      notes += "; no closed-loop trajectory: gaze cannot be projected";
    }
    if (!gaze.empty()) {
      std::string schema;
      rec.sources.push_back(open_eye_gaze(gaze, &schema));
      rec.info.has_gaze = true;
      notes += fmt::format("; gaze {} ({} schema)", fs::path(gaze).filename().string(), schema);
      if (schema == "gen2") notes += " — Gen2 recording: the Gen1 CPF default is only approximate (flagged)";
    }
    std::string wp = first_existing(dir, {"hand_tracking/wrist_and_palm_poses.csv"});
    if (hands && !wp.empty()) {
      rec.sources.push_back(open_wrist_and_palm(wp));
      rec.info.has_hands = true;
    }
    rec.info.notes = notes;
    out.push_back(std::move(rec));
  }
  return out;
}

}  // namespace pr
