#include "nodes/eval/dataset_io.hpp"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "nodes/io/csv.hpp"  // DataError
#include "nodes/io/npy.hpp"

namespace pr::eval {
namespace fs = std::filesystem;
using json = nlohmann::json;

DatasetIndex read_index(const std::string& dir) {
  const std::string path = (fs::path(dir) / "index.json").string();
  std::ifstream in(path);
  if (!in) throw DataError(path, "cannot read (not a curated dataset folder?)");
  json j;
  try {
    j = json::parse(in);
  } catch (const json::exception& e) {
    throw DataError(path, std::string("malformed JSON: ") + e.what());
  }
  if (!j.is_object() || !j.contains("sequences") || !j["sequences"].is_array())
    throw DataError(path, "no \"sequences\" list");
  DatasetIndex idx;
  idx.dir = dir;
  if (j.contains("split_seed")) idx.split_info["split_seed"] = j["split_seed"];
  if (j.contains("train_fraction")) idx.split_info["train_fraction"] = j["train_fraction"];
  std::size_t i = 0;
  for (const json& s : j["sequences"]) {
    const std::string where = path + ": sequences[" + std::to_string(i++) + "]";
    try {
      IndexEntry e;
      e.id = s.at("id").get<std::string>();
      e.dataset = s.at("dataset").get<std::string>();
      e.recording = s.value("recording", "");
      e.action = s.value("action", "");
      e.split = s.value("split", "");
      e.frame = s.value("frame", "world");
      e.n_frames = s.at("n_frames").get<int>();
      e.prime_frame = s.at("prime_frame").get<int>();
      const auto c = s.at("target").at("center").get<std::vector<double>>();
      if (c.size() != 3) throw DataError(where, "target.center is not 3 numbers");
      e.target = Vec3(c[0], c[1], c[2]);
      if (const json& t = s.at("target"); t.contains("min") && t.contains("max")) {
        const auto lo = t.at("min").get<std::vector<double>>(), hi = t.at("max").get<std::vector<double>>();
        if (lo.size() != 3 || hi.size() != 3) throw DataError(where, "target.min/max are not 3 numbers");
        e.target_has_box = true;
        e.target_min = Vec3(lo[0], lo[1], lo[2]);
        e.target_max = Vec3(hi[0], hi[1], hi[2]);
      }
      e.joints = s.value("joints", "");
      e.gaze = s.value("gaze", "");
      e.features = s.value("features", "");
      e.conditions = s.value("conditions", "");
      e.text = s.value("text", "");
      idx.sequences.push_back(std::move(e));
    } catch (const json::exception& ex) {
      throw DataError(where, std::string("bad entry: ") + ex.what());
    }
  }
  return idx;
}

Motion read_motion(const std::string& path, int expected_frames) {
  const NpyArray a = read_npy(path);
  if (a.shape.size() != 3 || a.shape[1] != kBodyJoints || a.shape[2] != 3) {
    std::string shape;
    for (std::size_t d : a.shape) shape += (shape.empty() ? "" : ", ") + std::to_string(d);
    throw DataError(path, "expected joints of shape (T, 22, 3), got (" + shape + ")");
  }
  if (expected_frames >= 0 && a.shape[0] != static_cast<std::size_t>(expected_frames))
    throw DataError(path, std::to_string(a.shape[0]) + " frames, the sequence has " + std::to_string(expected_frames));
  Motion m(a.shape[0]);
  for (std::size_t f = 0; f < m.size(); ++f)
    for (int j = 0; j < kBodyJoints; ++j) {
      const double* v = &a.data[(f * kBodyJoints + static_cast<std::size_t>(j)) * 3];
      m[f][j] = Vec3(v[0], v[1], v[2]);
      if (!m[f][j].allFinite())
        throw DataError(path, "frame " + std::to_string(f) + " joint " + std::to_string(j) + " is not finite");
    }
  return m;
}

GroundTruth read_ground_truth(const DatasetIndex& index, const IndexEntry& e) {
  GroundTruth g;
  g.id = e.id;
  g.dataset = e.dataset;
  g.recording = e.recording;
  g.action = e.action;
  g.prime_frame = e.prime_frame;
  g.target = e.target;
  g.joints = read_motion((fs::path(index.dir) / e.joints).string(), e.n_frames);
  return g;
}

std::pair<std::map<std::string, Theta0>, Theta0> fit_theta0(const DatasetIndex& index, const std::string& split) {
  std::map<std::string, std::vector<double>> angles;
  for (const IndexEntry& e : index.sequences) {
    if (e.split != split || e.gaze.empty() || e.joints.empty()) continue;
    const Motion m = read_motion((fs::path(index.dir) / e.joints).string(), e.n_frames);
    const std::string gaze_path = (fs::path(index.dir) / e.gaze).string();
    const NpyArray g = read_npy(gaze_path);
    if (g.shape.size() != 2 || g.shape[0] != m.size() || g.shape[1] != 3)
      throw DataError(gaze_path, "gaze is not (" + std::to_string(m.size()) + ",3)");
    auto& out = angles[e.dataset];
    for (std::size_t f = 0; f < m.size(); ++f)
      if (auto a = gaze_pitch_offset(m[f], Vec3(g.data[3 * f], g.data[3 * f + 1], g.data[3 * f + 2]))) out.push_back(*a);
  }
  std::map<std::string, Theta0> per;
  std::vector<double> all;
  for (auto& [d, v] : angles) {
    if (v.empty()) continue;
    per[d] = {median(v), "fitted", v.size()};
    all.insert(all.end(), v.begin(), v.end());
  }
  Theta0 fallback;
  if (!all.empty()) fallback = {median(all), "pooled", all.size()};
  return {per, fallback};
}

std::optional<std::pair<BodyPose, std::size_t>> mean_pose(const DatasetIndex& index, const std::string& split) {
  BodyPose sum;
  sum.fill(Vec3::Zero());
  std::size_t frames = 0;
  for (const IndexEntry& e : index.sequences) {
    if (e.split != split || e.joints.empty()) continue;
    for (const BodyPose& p : read_motion((fs::path(index.dir) / e.joints).string(), e.n_frames)) {
      for (int j = 0; j < kBodyJoints; ++j) sum[j] += p[j];
      ++frames;
    }
  }
  if (frames == 0) return std::nullopt;
  for (auto& j : sum) j /= static_cast<double>(frames);
  return std::make_pair(sum, frames);
}

}  // namespace pr::eval
