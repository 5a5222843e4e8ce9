#include "nodes/adt_reader.hpp"

#include <algorithm>
#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <nlohmann/json.hpp>

#include "nodes/algo/aria.hpp"
#include "nodes/io/json_stream.hpp"
#include "nodes/readers/aria_csv.hpp"
#include "nodes/readers/paths.hpp"

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace pr {

BodyPose adt_joints_to_smpl(const std::vector<Vec3>& j) {
  // ADT order: 0 Skeleton, 1 Ab, 2 Chest, 3 Neck, 4 Head, 5 LShoulder, 6 LUArm, 7 LFArm, 8 LHand,
  // 9-23 left fingers, 24 RShoulder, 25 RUArm, 26 RFArm, 27 RHand, 28-42 right fingers,
  // 43 LThigh, 44 LShin, 45 LFoot, 46 LToe, 47 RThigh, 48 RShin, 49 RFoot, 50 RToe.
  BodyPose b;
  b[0] = j[0];
  b[1] = j[43];
  b[2] = j[47];
  b[3] = j[1];
  b[4] = j[44];
  b[5] = j[48];
  b[6] = 0.5 * (j[1] + j[2]);
  b[7] = j[45];
  b[8] = j[49];
  b[9] = j[2];
  b[10] = j[46];
  b[11] = j[50];
  b[12] = j[3];
  b[13] = j[5];
  b[14] = j[24];
  b[15] = j[4];
  b[16] = j[6];
  b[17] = j[25];
  b[18] = j[7];
  b[19] = j[26];
  b[20] = j[8];
  b[21] = j[27];
  return b;
}

namespace {

json read_json(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw DataError(path, "cannot open");
  try {
    return json::parse(in);
  } catch (const json::parse_error& e) {
    throw DataError(path, fmt::format("malformed JSON (byte {}): {}", e.byte, e.what()));
  } catch (const json::exception& e) {  // a number too large for a double, ... (fuzz/adt_fuzz)
    throw DataError(path, fmt::format("malformed JSON: {}", e.what()));
  }
}

/// Runs f on a parsed file; a value of the wrong type in it (a number where a name belongs) is a
/// DataError naming the file, not nlohmann's bare type_error (which escaped before: fuzz/adt_fuzz).
template <class F>
auto with_json_types(const std::string& path, F&& f) {
  try {
    return f();
  } catch (const json::exception& e) {
    throw DataError(path, fmt::format("unexpected JSON content: {}", e.what()));
  }
}

/// Body frames of an ADT Skeleton_*.json, streamed: the array is cut into runs of frames
/// (serial), each run parsed on any thread, then ordered.
class SkeletonSource : public ParallelSource {
 public:
  explicit SkeletonSource(const std::string& path)
      : stream_(path, "frames"), batcher_("skeleton", path, true, nullptr, BatchLimits{}) {}
  std::string name() const override { return "skeleton"; }

  bool read_chunk(RawChunk& c) override {
    if (done_) return false;
    std::string text;
    std::size_t line = 0;
    try {
      while (c.items.size() < 64 && stream_.next(text, line)) {
        c.items.push_back(std::move(text));
        c.item_lines.push_back(line);
      }
      if (c.items.size() < 64) done_ = true;
    } catch (const DataError& e) {  // truncated file: keep what was read, report, stop
      c.read_error = e.what();
      c.read_error_where = e.where();
      done_ = true;
    }
    c.last = done_;
    return !c.items.empty() || !c.read_error.empty();
  }

  std::unique_ptr<ParsedChunk> parse_chunk(const RawChunk& c) const override {
    auto out = std::make_unique<ParsedSamples<BodySample>>();
    out->read_error = c.read_error;
    out->read_error_where = c.read_error_where;
    std::vector<Vec3> joints;
    for (std::size_t i = 0; i < c.items.size(); ++i) {
      const std::string where = fmt::format("{}:{}", stream_.path(), c.item_lines[i]);
      try {
        BodySample s;
        joints.clear();
        bool have_t = false;
        JsonCursor cur(c.items[i], where);
        cur.object([&](std::string_view k) {
          if (k == "joints") {
            cur.array([&](std::size_t) {
              Vec3 v;
              cur.array([&](std::size_t j) {
                if (j > 2) cur.fail("a joint has more than 3 coordinates");
                v[static_cast<int>(j)] = cur.number();
              });
              joints.push_back(v);
            });
          } else if (k == "timestamp_ns") {
            s.t = cur.integer();
            have_t = true;
          } else {
            cur.skip();
          }
        });
        if (!have_t) throw DataError(where, "frame has no timestamp_ns");
        if (joints.size() != 51) throw DataError(where, fmt::format("frame has {} joints, expected 51", joints.size()));
        s.joints = adt_joints_to_smpl(joints);
        out->samples.push_back(s);
        out->lines.push_back(c.item_lines[i]);
      } catch (const DataError& e) {
        out->errors.push_back({out->samples.size(), error_envelope(name(), e.where(), e.what())});
      }
    }
    return out;
  }

  void order_chunk(ParsedChunk* in, bool last, std::vector<Envelope>& out) override {
    ParsedSamples<BodySample> empty;
    batcher_.order(in ? static_cast<ParsedSamples<BodySample>&>(*in) : empty, last, out);
  }

 private:
  JsonArrayStream stream_;
  OrderedBatcher<BodyBatch> batcher_;
  bool done_ = false;
};

void read_objects(const fs::path& dir, Recording& rec) {
  const std::string inst_path = (dir / "instances.json").string();
  std::map<std::uint64_t, ObjectInfo> objects;
  if (fs::exists(inst_path)) {
    json inst = read_json(inst_path);
    if (!inst.is_object()) throw DataError(inst_path, "expected an object of instances");
    with_json_types(inst_path, [&] {
      for (const auto& [uid_s, o] : inst.items()) {
        if (!o.is_object()) continue;
        if (o.value("instance_type", "object") != "object") continue;  // the human
        ObjectInfo info;
        std::uint64_t uid = 0;
        if (!parse_uint64(uid_s, uid)) throw DataError(inst_path, fmt::format("instance key '{}' is not a uid", uid_s));
        info.uid = uid;
        info.name = o.value("instance_name", uid_s);
        info.category = o.value("category", "");
        info.is_dynamic = o.value("motion_type", "static") == "dynamic";
        objects[uid] = info;
      }
    });
  }
  const std::string box_path = (dir / "3d_bounding_box.csv").string();
  if (fs::exists(box_path)) {
    CsvReader csv(box_path);  // small: read row by row
    int uid = csv.require("object_uid");
    int c[6] = {csv.require("p_local_obj_xmin[m]"), csv.require("p_local_obj_xmax[m]"), csv.require("p_local_obj_ymin[m]"),
                csv.require("p_local_obj_ymax[m]"), csv.require("p_local_obj_zmin[m]"), csv.require("p_local_obj_zmax[m]")};
    for (;;) {
      try {
        if (!csv.next()) break;
        auto& info = objects[csv.uinteger(uid)];
        info.uid = csv.uinteger(uid);
        info.box_min = {csv.real(c[0]), csv.real(c[2]), csv.real(c[4])};
        info.box_max = {csv.real(c[1]), csv.real(c[3]), csv.real(c[5])};
        if ((info.box_max - info.box_min).minCoeff() < 0) throw DataError(csv.where(), "box min exceeds max");
        info.has_box = true;
      } catch (const DataError& e) {
        rec.preamble.push_back(error_envelope("adt_reader", e.where(), e.what()));
      }
    }
  }
  ObjectInfoBatch batch;
  for (auto& [uid, o] : objects) batch.objects.push_back(o);
  rec.preamble.insert(rec.preamble.begin(), make_envelope(0, 0, 0, std::move(batch)));
}

std::string skeleton_file(const fs::path& dir) {
  // The association names the skeleton ("Skeleton_T" → Skeleton_T.json); else any Skeleton_*.json.
  const auto assoc = dir / "skeleton_aria_association.json";
  if (fs::exists(assoc)) {
    json a = read_json(assoc.string());
    const std::string name = with_json_types(assoc.string(), [&] {
      const bool listed = a.is_object() && a.contains("SkeletonMetadata") && a["SkeletonMetadata"].is_array() &&
                          !a["SkeletonMetadata"].empty();
      return listed ? a["SkeletonMetadata"][0].value("SkeletonName", "") : std::string();
    });
    // The name becomes part of a file name: one that is not a plain file name (a separator, or
    // too long for the file system) is refused here, where std::filesystem would throw "File name
    // too long" naming nothing of ours.
    if (!name.empty() && !plain_file_name("Skeleton_" + name + ".json"))
      throw DataError(assoc.string(),
                      fmt::format("SkeletonName '{}' is not a plain file name (a separator, or over 255 bytes as "
                                  "Skeleton_NAME.json)",
                                  shown_name(name)));
    for (const auto& f : {name + ".json", "Skeleton_" + name + ".json"})
      if (!name.empty() && fs::exists(dir / f)) return (dir / f).string();
  }
  std::vector<std::string> found;
  for (const auto& e : fs::directory_iterator(dir)) {
    auto n = e.path().filename().string();
    if (n.rfind("Skeleton_", 0) == 0 && e.path().extension() == ".json") found.push_back(e.path().string());
  }
  std::sort(found.begin(), found.end());
  return found.empty() ? std::string() : found.front();
}

}  // namespace

std::vector<Recording> open_adt(const Params& p) {
  const auto paths = p.list("path");
  const std::string gaze_opt = p.str("gaze");
  const bool body = p.flag("body", true);
  const std::string dataset_opt = p.str("dataset");
  p.check_all_used("adt_reader");
  if (paths.empty()) throw ConfigError("adt_reader: path= is required");

  std::vector<Recording> out;
  for (const auto& d : paths) {
    fs::path dir(d);
    if (!fs::is_directory(dir)) throw ConfigError(fmt::format("adt_reader: {} is not a folder", d));
    Recording rec;
    std::string dataset = "adt";
    if (fs::exists(dir / "metadata.json")) {
      const std::string meta = (dir / "metadata.json").string();
      json m = read_json(meta);
      if (!m.is_object()) throw DataError(meta, "expected a JSON object");
      if (with_json_types(meta, [&] { return m.value("dataset_name", ""); }).rfind("primereach", 0) == 0) dataset = "generated";
    }
    rec.info.dataset = dataset_opt.empty() ? dataset : dataset_opt;
    rec.info.recording = recording_name(dir);
    rec.info.source = d;
    rec.info.world_up = 'y';
    rec.info.device_T_gaze = aria::default_device_T_cpf();
    std::string notes = "T_device_cpf: Gen1 CAD default";

    const std::string traj = first_existing(dir, {"aria_trajectory.csv"});
    if (traj.empty()) throw ConfigError(fmt::format("adt_reader: {} has no aria_trajectory.csv", d));
    rec.sources.push_back(open_closed_loop_trajectory(traj));
    rec.info.has_pose = true;

    const std::string gaze = gaze_opt.empty() ? first_existing(dir, {"eyegaze.csv", "mps/eye_gaze/general_eye_gaze.csv"})
                                              : resolve(dir, gaze_opt);
    if (!gaze.empty()) {
      std::string schema;
      rec.sources.push_back(open_eye_gaze(gaze, &schema));
      rec.info.has_gaze = true;
      notes += fmt::format("; gaze {} ({} schema)", fs::path(gaze).filename().string(), schema);
    }
    if (fs::exists(dir / "scene_objects.csv")) {
      read_objects(dir, rec);
      rec.sources.push_back(open_object_poses((dir / "scene_objects.csv").string()));
      rec.info.has_objects = true;
    }
    if (body) {
      std::string skel = skeleton_file(dir);
      if (!skel.empty()) {
        rec.sources.push_back(std::make_unique<SkeletonSource>(skel));
        rec.info.has_body = true;
        notes += "; body " + fs::path(skel).filename().string() + " (51 joints mapped to 22)";
      }
    }
    rec.info.notes = notes;
    out.push_back(std::move(rec));
  }
  return out;
}

}  // namespace pr
