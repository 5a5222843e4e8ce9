#include "nodes/hot3d_reader.hpp"

#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>

#include "nodes/algo/aria.hpp"
#include "nodes/io/json_stream.hpp"
#include "nodes/readers/aria_csv.hpp"
#include "nodes/readers/paths.hpp"

namespace fs = std::filesystem;

namespace pr {

TimeNs estimate_timecode_offset(const std::string& headset_csv, const std::string& closed_loop_csv, double* residual_m) {
  // The first headset row whose pose differs from the previous one: a static start would make
  // the first pose match many trajectory rows.
  CsvReader hs(headset_csv);
  int ts = hs.require("timestamp[ns]");
  int tx = hs.require("t_wo_x[m]"), ty = hs.require("t_wo_y[m]"), tz = hs.require("t_wo_z[m]");
  int qw = hs.require("q_wo_w"), qx = hs.require("q_wo_x"), qy = hs.require("q_wo_y"), qz = hs.require("q_wo_z");
  TimeNs t_ref = kNoTime;
  Pose ref;
  bool have_prev = false;
  Pose prev;
  TimeNs t_first = kNoTime;
  Pose first;
  for (int rows = 0; rows < 100000 && hs.next(); ++rows) {
    Pose cur{Vec3(hs.real(tx), hs.real(ty), hs.real(tz)), read_quat(hs.row(), qw, qx, qy, qz)};
    TimeNs t = hs.integer(ts);
    if (t_first == kNoTime) { t_first = t; first = cur; }
    if (have_prev && ((cur.t - prev.t).norm() > 1e-6 || cur.q.angularDistance(prev.q) > 1e-6)) {
      t_ref = t;
      ref = cur;
      break;
    }
    prev = cur;
    have_prev = true;
  }
  if (t_ref == kNoTime) { t_ref = t_first; ref = first; }
  if (t_ref == kNoTime) throw DataError(headset_csv, "no rows to align with the MPS trajectory");

  CsvReader cl(closed_loop_csv);
  int cts = cl.require("tracking_timestamp_us");
  int cx = cl.require("tx_world_device"), cy = cl.require("ty_world_device"), cz = cl.require("tz_world_device");
  int cqx = cl.require("qx_world_device"), cqy = cl.require("qy_world_device"), cqz = cl.require("qz_world_device"),
      cqw = cl.require("qw_world_device");
  double best = std::numeric_limits<double>::infinity();
  TimeNs best_t = kNoTime;
  for (;;) {
    try {
      if (!cl.next()) break;
      Vec3 p(cl.real(cx), cl.real(cy), cl.real(cz));
      double d = (p - ref.t).norm();
      if (d > best + 0.01) continue;
      Quat q = read_quat(cl.row(), cqw, cqx, cqy, cqz);
      d += 0.1 * q.angularDistance(ref.q);  // 0.1 m per radian
      if (d < best) {
        best = d;
        best_t = us_to_ns(cl.row(), cts);
      }
    } catch (const DataError&) {
      continue;  // bad rows are reported when the file is read for real
    }
  }
  if (best_t == kNoTime) throw DataError(closed_loop_csv, "no rows to align the HOT3D ground truth with");
  if (residual_m) *residual_m = best;
  return best_t - t_ref;
}

namespace {

/// Wrist positions from HOT3D's hand-pose JSONL (one frame per line; "0" left, "1" right).
class HandPoseSource : public Source {
 public:
  HandPoseSource(const std::string& path, TimeNs offset) : path_(path), in_(path), offset_(offset), queue_(BatchLimits{}) {
    if (!in_) throw DataError(path, "cannot open");
  }
  std::string name() const override { return "hand_poses"; }
  bool next(Envelope& out) override {
    std::string line;
    while (!queue_.pop(out)) {
      if (done_) return false;
      if (!std::getline(in_, line)) {
        done_ = true;
        queue_.flush();
        continue;
      }
      ++line_no_;
      if (line.empty()) continue;
      const std::string where = fmt::format("{}:{}", path_, line_no_);
      try {
        HandSample s;
        bool have_t = false;
        JsonCursor c(line, where);
        c.object([&](std::string_view k) {
          if (k == "timestamp_ns") {
            s.t = c.integer() + offset_;
            have_t = true;
          } else if (k == "hand_poses") {
            c.object([&](std::string_view hand) {
              Vec3 t = Vec3::Zero();
              bool have = false;
              c.object([&](std::string_view field) {
                if (field != "wrist_xform") return c.skip();
                c.object([&](std::string_view part) {
                  if (part != "t_xyz") return c.skip();
                  c.array([&](std::size_t i) {
                    if (i > 2) c.fail("t_xyz has more than 3 values");
                    t[static_cast<int>(i)] = c.number();
                  });
                  have = true;
                });
              });
              if (!have) return;
              if (hand == "0") { s.left_wrist = s.left_palm = t; s.left_valid = true; }
              else if (hand == "1") { s.right_wrist = s.right_palm = t; s.right_valid = true; }
            });
          } else {
            c.skip();
          }
        });
        if (!have_t) throw DataError(where, "line has no timestamp_ns");
        if (last_ != kNoTime && s.t <= last_)
          throw DataError(where, s.t == last_ ? "duplicate timestamp, line skipped" : "timestamp goes backwards, line skipped");
        last_ = s.t;
        queue_.add(s);
      } catch (const DataError& e) {
        queue_.push(error_envelope(name(), e.where(), e.what(), last_ == kNoTime ? 0 : last_));
      }
    }
    return true;
  }

 private:
  std::string path_;
  std::ifstream in_;
  TimeNs offset_;
  BatchQueue<HandBatch> queue_;
  TimeNs last_ = kNoTime;
  std::size_t line_no_ = 0;
  bool done_ = false;
};

}  // namespace

std::vector<Recording> open_hot3d(const Params& p) {
  const auto paths = p.list("path");
  const std::string library_opt = p.str("object_library");
  const bool have_offset = p.has("time_offset_ns");
  const TimeNs offset_opt = p.integer("time_offset_ns", 0);
  const std::string dataset = p.str("dataset", "hot3d");
  p.check_all_used("hot3d_reader");
  if (paths.empty()) throw ConfigError("hot3d_reader: path= is required");

  std::vector<Recording> out;
  for (const auto& d : paths) {
    fs::path dir(d);
    if (!fs::is_directory(dir)) throw ConfigError(fmt::format("hot3d_reader: {} is not a folder", d));
    Recording rec;
    rec.info.dataset = dataset;
    rec.info.recording = recording_name(dir);
    rec.info.source = d;
    rec.info.world_up = 'z';
    rec.info.device_T_gaze = aria::default_device_T_cpf();
    std::string notes = "T_device_cpf: Gen1 CAD default; in-hand test on wrist positions (no hand meshes)";

    const std::string traj = first_existing(dir, {"mps/slam/closed_loop_trajectory.csv"});
    const std::string headset = first_existing(dir, {"headset_trajectory.csv"});
    TimeNs offset = offset_opt;
    if (!have_offset) {
      if (traj.empty() || headset.empty())
        throw ConfigError(fmt::format("hot3d_reader: {}: need mps/slam/closed_loop_trajectory.csv and "
                                      "headset_trajectory.csv to align clocks (or pass time_offset_ns=)", d));
      double residual = 0;
      offset = estimate_timecode_offset(headset, traj, &residual);
      notes += fmt::format("; time code → device offset {} ns estimated from headset poses (residual {:.2g})", offset,
                           residual);
    }
    if (!traj.empty()) {
      rec.sources.push_back(open_closed_loop_trajectory(traj));
      rec.info.has_pose = true;
    }
    const std::string gaze = first_existing(dir, {"mps/eye_gaze/personalized_eye_gaze.csv", "mps/eye_gaze/general_eye_gaze.csv"});
    if (!gaze.empty()) {
      std::string schema;
      rec.sources.push_back(open_eye_gaze(gaze, &schema));
      rec.info.has_gaze = true;
      notes += fmt::format("; gaze {} ({} schema)", fs::path(gaze).filename().string(), schema);
    }
    // Object names from the library; every object in dynamic_objects.csv is dynamic.
    // object_library= if given; else inside the recording (generated recordings carry their own),
    // else next to it (the HOT3D download's layout).
    std::string library = library_opt;
    if (library.empty()) {
      library = (folder(dir) / "object_library").string();
      if (!fs::exists(fs::path(library) / "instance.json")) library = (folder(dir).parent_path() / "object_library").string();
    }
    std::map<std::uint64_t, ObjectInfo> infos;
    if (fs::exists(fs::path(library) / "instance.json")) {
      std::ifstream in(fs::path(library) / "instance.json");
      try {
        auto j = nlohmann::json::parse(in);
        for (const auto& [k, v] : j.items()) {
          std::uint64_t uid;
          if (!parse_uint64(k, uid)) continue;
          infos[uid] = {uid, v.value("instance_name", k), "", true, false, Vec3::Zero(), Vec3::Zero()};
        }
      } catch (const nlohmann::json::exception& e) {
        rec.preamble.push_back(error_envelope("hot3d_reader", (fs::path(library) / "instance.json").string(), e.what()));
      }
    }
    const std::string objects = first_existing(dir, {"dynamic_objects.csv"});
    if (!objects.empty()) {
      ObjectInfoBatch batch;
      for (auto& [uid, o] : infos) batch.objects.push_back(o);
      rec.preamble.insert(rec.preamble.begin(), make_envelope(0, 0, 0, std::move(batch)));
      rec.sources.push_back(open_object_poses(objects, offset));
      rec.info.has_objects = true;
    }
    const std::string hands = first_existing(dir, {"mano_hand_pose_trajectory.jsonl", "umetrack_hand_pose_trajectory.jsonl"});
    if (!hands.empty()) {
      rec.sources.push_back(std::make_unique<HandPoseSource>(hands, offset));
      rec.info.has_hands = true;
    }
    rec.info.notes = notes;
    out.push_back(std::move(rec));
  }
  return out;
}

}  // namespace pr
