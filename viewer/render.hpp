#pragma once
// Stick-figure renders in the manner of MDM's (primereach render): one sequence of a curated
// dataset, ground truth and any predictions side by side, drawn with cairo from ONE fixed
// perspective camera and written as a PNG still, an H.264 .mp4 or a .gif, with a JSON sidecar
// that gives the camera exactly, so anyone can project joints to pixels:
//   pixel (u, v) in panel i = (p.x / p.z + x_offset_i, p.y / p.z),   p = K·(R·X + t)
// X in the sequence's frame (Y up, metres); camera x right, y down, z forward; pixel (i, j)
// covers [i, i+1) × [j, j+1), (0, 0) the image's top-left corner.
// Files are written under a temporary name in the same folder and renamed into place.
#include <array>
#include <cstdint>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <nlohmann/json.hpp>

#include "nodes/eval/motion_metrics.hpp"

namespace pr::viewer {

struct Rgb {
  std::uint8_t r = 0, g = 0, b = 0;
  bool operator==(const Rgb&) const = default;
};
std::string hex(Rgb c);  // "#rrggbb"

/// One panel: a method's motion (its length may differ from the others').
struct RenderPanel {
  std::string method, source;  // the title; where it came from ("ground truth" or the folder)
  eval::Motion joints;
  std::vector<std::optional<Vec3>> gaze;  // per frame, unit direction (ground truth only; may be empty)
  int reach_frame = -1;                   // first_reach_frame: −1 when the wrists never reach
  Rgb color;                              // the joints' colour; bones are shades of it
};

struct RenderScene {
  std::string id, dataset;
  int prime_frame = -1;
  Vec3 target = Vec3::Zero();  // the point reached for
  bool target_has_box = false;
  Vec3 target_min = Vec3::Zero(), target_max = Vec3::Zero();
  std::vector<RenderPanel> panels;
  int frames() const;  // the longest panel's; shorter ones hold their last frame
};

/// The method colours in panel order (ground truth first), cycling.
Rgb panel_color(std::size_t panel);

/// A pinhole camera: p = K·(R·X + t), pixel = (p.x/p.z, p.y/p.z) within one panel.
struct Camera {
  Eigen::Matrix3d K = Eigen::Matrix3d::Identity(), R = Eigen::Matrix3d::Identity();
  Eigen::Vector3d t = Eigen::Vector3d::Zero();
  Eigen::Vector3d eye = Eigen::Vector3d::Zero(), look_at = Eigen::Vector3d::Zero();
  int width = 0, height = 0;  // one panel
  double azimuth_deg = 0, elevation_deg = 0, vertical_fov_deg = 0;
  Eigen::Vector3d to_camera(const Vec3& x) const { return R * x + t; }
  nlohmann::json to_json() const;
};

/// The camera for a whole render: looking at the centre of the box around every panel's joints
/// (all frames) and the target, from an elevated three-quarter view (azimuth from +Z towards +X,
/// elevation above the ground), at the distance that fits every one of those points inside the
/// panel's drawing area (clear of the title and the timeline).
Camera fit_camera(const RenderScene& scene, int panel_width, int panel_height, double azimuth_deg = 35,
                  double elevation_deg = 25, double vertical_fov_deg = 40);

/// Draws frames of a scene into one ARGB32 image (panels side by side). Owns its cairo surface.
class FrameRenderer {
 public:
  FrameRenderer(const RenderScene& scene, const Camera& camera, int fps);
  ~FrameRenderer();
  FrameRenderer(const FrameRenderer&) = delete;
  FrameRenderer& operator=(const FrameRenderer&) = delete;

  void draw(int frame);
  /// Cairo's ARGB32 pixels of the last drawn frame: per pixel B, G, R, A bytes on little-endian hosts.
  const std::uint8_t* data() const;
  int stride() const;
  int width() const;  // all panels
  int height() const;
  /// Every solid colour the drawing uses (background, grid, text, gaze, target, each panel's
  /// joint colour and shades): a fixed palette for the GIF encoder.
  std::vector<Rgb> solid_colors() const;
  static Rgb background();
  /// Writes the last drawn frame as PNG (cairo's writer) to `path` as it is (not atomically).
  void write_png(const std::string& path) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

enum class OutputFormat { png, mp4, gif };
/// From the file's extension (case-insensitive); nullopt for anything else.
std::optional<OutputFormat> output_format(const std::string& path);

struct RenderOptions {
  std::string out;
  int frame = 0;                  // the still's frame (png)
  int width = 480, height = 480;  // one panel
  int fps = 20;
};

/// Renders `scene` to options.out (format from its extension) and writes the sidecar
/// options.out + ".json", both atomically. Videos log progress about every second. Returns the
/// sidecar. Throws std::invalid_argument for bad options (frame out of range, sizes, extension)
/// and std::runtime_error when encoding or writing fails (nothing is left at options.out then).
nlohmann::json render_to_file(const RenderScene& scene, const RenderOptions& options);

/// Loading a scene from a dataset folder. Predictions are (dir, method); an empty method takes
/// the folder's name.
struct PredictionSource {
  std::string dir, method;
};
struct LoadedScene {
  RenderScene scene;
  std::vector<std::string> dropped;  // one error per prediction left out (names the folder or file)
};
/// Throws DataError naming DATASET/index.json for an unknown id, a sequence without motion, or an
/// unreadable ground truth. A missing folder, or a missing or malformed DIR/<id>.npy, only drops
/// that panel (logged as an error and listed in `dropped`). A malformed gaze file is a warning.
LoadedScene load_scene(const std::string& dataset, const std::string& id, const std::vector<PredictionSource>& preds);

// ---- Reading back what was written (tests, checks) ----------------------------------------

/// An 8-bit RGB image.
struct Image {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgb;  // row-major, 3 bytes per pixel
  Rgb at(int x, int y) const;
};
/// Reads a PNG (cairo's reader); throws std::runtime_error naming the file.
Image read_png(const std::string& path);

/// What libavformat says about a video file's best video stream; frames are counted by reading
/// every packet of it.
struct VideoProbe {
  std::string container, codec, pix_fmt;
  int width = 0, height = 0;
  long frames = 0;
  double fps = 0;         // the stream's average frame rate
  double duration_s = 0;  // frames × their durations
};
/// Throws std::runtime_error naming the file when libavformat cannot open or read it.
VideoProbe probe_video(const std::string& path);
/// Decodes frame `frame` (0-based, presentation order) of a video as RGB; throws
/// std::runtime_error naming the file when it cannot, or when the video is shorter.
Image read_video_frame(const std::string& path, long frame);

}  // namespace pr::viewer
