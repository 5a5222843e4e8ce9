// The scene of a render (viewer/render.hpp): loading one sequence and its predictions from a
// dataset folder, the method colours, and the one fixed camera that fits everything.
#include <algorithm>
#include <cmath>
#include <filesystem>

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include "nodes/eval/dataset_io.hpp"
#include "nodes/io/csv.hpp"
#include "nodes/io/npy.hpp"
#include "viewer/render.hpp"
#include "viewer/render_layout.hpp"

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace pr::viewer {

std::string hex(Rgb c) { return fmt::format("#{:02x}{:02x}{:02x}", c.r, c.g, c.b); }

int RenderScene::frames() const {
  std::size_t n = 0;
  for (const RenderPanel& p : panels) n = std::max(n, p.joints.size());
  return static_cast<int>(n);
}

Rgb panel_color(std::size_t panel) {
  // Ground truth blue, then orange, green, purple, teal, brown, olive: apart from each other and
  // from the gaze ray's pink and the target's brown-grey.
  static constexpr std::array<Rgb, 7> kColors = {{{0x2f, 0x6d, 0xb5},
                                                  {0xe3, 0x6b, 0x1c},
                                                  {0x2e, 0x9a, 0x46},
                                                  {0x8a, 0x4f, 0xc0},
                                                  {0x13, 0x9c, 0xa0},
                                                  {0xa8, 0x3a, 0x32},
                                                  {0x8a, 0x8a, 0x14}}};
  return kColors[panel % kColors.size()];
}

json Camera::to_json() const {
  auto mat = [](const Eigen::Matrix3d& m) {
    json rows = json::array();
    for (int r = 0; r < 3; ++r) rows.push_back({m(r, 0), m(r, 1), m(r, 2)});
    return rows;
  };
  auto vec = [](const Eigen::Vector3d& v) { return json::array({v.x(), v.y(), v.z()}); };
  return {{"convention",
           "p = K·(R·X + t); pixel (u, v) = (p[0]/p[2] + panel x_offset, p[1]/p[2]); X world (Y up, metres), "
           "camera x right, y down, z forward; pixel (i, j) covers [i, i+1) x [j, j+1), (0, 0) the top-left corner"},
          {"K", mat(K)},
          {"R", mat(R)},
          {"t", vec(t)},
          {"eye", vec(eye)},
          {"look_at", vec(look_at)},
          {"up", {0, 1, 0}},
          {"panel_width", width},
          {"panel_height", height},
          {"azimuth_deg", azimuth_deg},
          {"elevation_deg", elevation_deg},
          {"vertical_fov_deg", vertical_fov_deg}};
}

Camera fit_camera(const RenderScene& scene, int panel_width, int panel_height, double azimuth_deg, double elevation_deg,
                  double vertical_fov_deg) {
  std::vector<Vec3> points;
  for (const RenderPanel& p : scene.panels)
    for (const BodyPose& pose : p.joints) points.insert(points.end(), pose.begin(), pose.end());
  if (scene.target_has_box) {
    for (int c = 0; c < 8; ++c)
      points.emplace_back(c & 1 ? scene.target_max.x() : scene.target_min.x(),
                          c & 2 ? scene.target_max.y() : scene.target_min.y(),
                          c & 4 ? scene.target_max.z() : scene.target_min.z());
  }
  points.push_back(scene.target);
  Vec3 lo = points.front(), hi = points.front();
  for (const Vec3& p : points) {
    lo = lo.cwiseMin(p);
    hi = hi.cwiseMax(p);
  }
  const Vec3 centre = (lo + hi) / 2;
  // A still point still gets a body-sized view.
  const double radius = std::max(0.5, (hi - lo).norm() / 2);

  Camera cam;
  cam.width = panel_width;
  cam.height = panel_height;
  cam.azimuth_deg = azimuth_deg;
  cam.elevation_deg = elevation_deg;
  cam.vertical_fov_deg = vertical_fov_deg;
  const double f = 0.5 * panel_height / std::tan(vertical_fov_deg * M_PI / 360);
  cam.K << f, 0, 0.5 * panel_width, 0, f, 0.5 * panel_height, 0, 0, 1;
  const double az = azimuth_deg * M_PI / 180, el = elevation_deg * M_PI / 180;
  const Vec3 back(std::cos(el) * std::sin(az), std::sin(el), std::cos(el) * std::cos(az));  // centre → eye
  const Vec3 forward = -back;
  const Vec3 right = forward.cross(Vec3::UnitY()).normalized();
  const Vec3 down = forward.cross(right);
  cam.R.row(0) = right.transpose();
  cam.R.row(1) = down.transpose();
  cam.R.row(2) = forward.transpose();
  cam.look_at = centre;

  const Layout layout(panel_width, panel_height);
  auto place = [&](double distance) {
    cam.eye = centre + distance * back;
    cam.t = -cam.R * cam.eye;
  };
  auto fits = [&](double distance) {
    place(distance);
    for (const Vec3& x : points) {
      const Eigen::Vector3d p = cam.K * cam.to_camera(x);
      if (p.z() <= 1e-6) return false;
      const double u = p.x() / p.z(), v = p.y() / p.z();
      if (u < layout.safe_left || u > layout.safe_right || v < layout.safe_top || v > layout.safe_bottom) return false;
    }
    return true;
  };
  // Every point is within `radius` of the centre, so beyond it all are in front of the camera;
  // the image of the points only shrinks as the camera backs away: bisect for the closest fit.
  double near = radius * 1.01, far = radius * 4;
  while (!fits(far)) far *= 2;
  if (fits(near)) far = near;
  for (int i = 0; i < 60 && far - near > 1e-6 * far; ++i) {
    const double mid = 0.5 * (near + far);
    (fits(mid) ? far : near) = mid;
  }
  place(far);
  return cam;
}

namespace {

std::vector<std::optional<Vec3>> read_gaze(const std::string& path, std::size_t frames) {
  std::vector<std::optional<Vec3>> out;
  try {
    const NpyArray a = read_npy(path);
    if (a.shape.size() != 2 || a.shape[0] != frames || a.shape[1] != 3) {
      spdlog::warn("render: {}: gaze of shape ({}), expected ({}, 3); drawn without gaze", path,
                   fmt::join(a.shape, ", "), frames);
      return {};
    }
    out.resize(frames);
    for (std::size_t f = 0; f < frames; ++f) {
      const Vec3 d(a.data[f * 3], a.data[f * 3 + 1], a.data[f * 3 + 2]);
      if (d.allFinite() && d.norm() > 1e-9) out[f] = d.normalized();
    }
  } catch (const std::exception& e) {
    spdlog::warn("render: {}; drawn without gaze", e.what());
    return {};
  }
  return out;
}

std::string folder_name(const std::string& dir) {
  fs::path p(dir);
  if (!p.has_filename()) p = p.parent_path();  // "runs/pred/"
  return fs::absolute(p).lexically_normal().filename().string();
}

}  // namespace

LoadedScene load_scene(const std::string& dataset, const std::string& id, const std::vector<PredictionSource>& preds) {
  const std::string index_path = (fs::path(dataset) / "index.json").string();
  const eval::DatasetIndex index = eval::read_index(dataset);
  const auto it = std::find_if(index.sequences.begin(), index.sequences.end(),
                               [&](const eval::IndexEntry& e) { return e.id == id; });
  if (it == index.sequences.end())
    throw DataError(index_path, fmt::format("no sequence with id '{}' ({} sequences)", id, index.sequences.size()));
  const eval::IndexEntry& e = *it;
  if (e.n_frames == 0 || e.joints.empty()) throw DataError(index_path, id + ": the sequence has no motion (no joints)");

  LoadedScene out;
  RenderScene& s = out.scene;
  s.id = id;
  s.dataset = dataset;
  s.prime_frame = e.prime_frame;
  s.target = e.target;
  s.target_has_box = e.target_has_box;
  s.target_min = e.target_min;
  s.target_max = e.target_max;
  const eval::MetricParams params;

  RenderPanel gt;
  gt.method = "Ground truth";
  gt.source = "ground truth";
  gt.joints = eval::read_motion((fs::path(dataset) / e.joints).string(), e.n_frames);
  if (!e.gaze.empty()) gt.gaze = read_gaze((fs::path(dataset) / e.gaze).string(), gt.joints.size());
  gt.reach_frame = eval::first_reach_frame(gt.joints, s.target, params);
  gt.color = panel_color(0);
  s.panels.push_back(std::move(gt));

  if (!preds.empty() && e.frame != "canonical")
    spdlog::warn("render: {}: joints are in the {} frame; predictions are in the canonical frame and may not line up",
                 id, e.frame.empty() ? "world" : e.frame);
  for (const PredictionSource& p : preds) {
    RenderPanel panel;
    panel.method = p.method.empty() ? folder_name(p.dir) : p.method;
    panel.source = p.dir;
    const std::string file = (fs::path(p.dir) / (id + ".npy")).string();
    std::string error;
    if (!fs::is_directory(p.dir)) {
      error = fmt::format("--pred {}: not a folder", p.dir);
    } else if (!fs::exists(file)) {
      error = fmt::format("{}: missing (no prediction for {} in {})", file, id, p.dir);
    } else {
      try {
        panel.joints = eval::read_motion(file);
        if (panel.joints.empty()) error = file + ": no frames";
      } catch (const std::exception& ex) {
        error = ex.what();  // DataError: "FILE: reason"
      }
    }
    if (!error.empty()) {
      spdlog::error("render: {} — panel '{}' left out", error, panel.method);
      out.dropped.push_back(error);
      continue;
    }
    panel.reach_frame = eval::first_reach_frame(panel.joints, s.target, params);
    panel.color = panel_color(s.panels.size());
    s.panels.push_back(std::move(panel));
  }
  return out;
}

}  // namespace pr::viewer
