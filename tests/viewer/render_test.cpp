// `primereach render` end to end on a dataset curated from a generated recording: a still's
// joints are where the sidecar's camera (projected here with the test's own code) puts them and
// nowhere else, videos have one frame per motion frame at 20 fps and show the still's picture,
// and bad input is named with the documented exit codes.
#include <cmath>
#include <filesystem>
#include <fstream>

#include <Eigen/Core>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "nodes/eval/dataset_io.hpp"
#include "nodes/io/npy.hpp"
#include "util/scenario_util.hpp"
#include "util/test_util.hpp"
#include "viewer/render.hpp"

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace pr {
namespace render_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

struct Fixture {
  std::string dir, dataset, pred;  // pred: the ground truth shifted 0.3 m along x
  eval::IndexEntry entry;
  eval::Motion gt, shifted;
};

// One recording curated once; the longest sequence with gaze is rendered.
const Fixture& fixture() {
  static const Fixture f = [] {
    Fixture x;
    x.dir = test::temp_dir("render");
    const std::string rec = test::scenario("render_rec", 60, 4, 3);
    x.dataset = x.dir + "/ds";
    const int rc = test::run_binary("curate --format adt " + rec + " --out " + x.dataset, x.dir + "/curate.log");
    EXPECT_EQ(rc, 0) << test::read_text(x.dir + "/curate.log");
    const eval::DatasetIndex index = eval::read_index(x.dataset);
    for (const eval::IndexEntry& e : index.sequences)
      if (!e.gaze.empty() && e.n_frames > x.entry.n_frames) x.entry = e;
    EXPECT_GT(x.entry.n_frames, 20);
    x.gt = eval::read_motion(x.dataset + "/" + x.entry.joints, x.entry.n_frames);
    x.shifted = x.gt;
    std::vector<float> flat;
    for (BodyPose& pose : x.shifted)
      for (Vec3& j : pose) {
        j.x() += 0.3;
        for (int c = 0; c < 3; ++c) flat.push_back(static_cast<float>(j[c]));
      }
    x.pred = x.dir + "/pred-shifted";
    fs::create_directories(x.pred);
    write_npy_f32(x.pred + "/" + x.entry.id + ".npy", {x.shifted.size(), 22, 3}, flat.data());
    return x;
  }();
  return f;
}

// The projection as the sidecar documents it, written here from K, R, t (not the renderer's code).
struct SidecarCamera {
  Eigen::Matrix3d K, R;
  Eigen::Vector3d t;
  explicit SidecarCamera(const json& cam) {
    for (int r = 0; r < 3; ++r) {
      for (int c = 0; c < 3; ++c) {
        K(r, c) = cam["K"][r][c].get<double>();
        R(r, c) = cam["R"][r][c].get<double>();
      }
      t(r) = cam["t"][r].get<double>();
    }
  }
  Eigen::Vector2d pixel(const Vec3& x, double x_offset) const {
    const Eigen::Vector3d p = K * (R * x + t);
    EXPECT_GT(p.z(), 0) << "behind the camera";
    return {p.x() / p.z() + x_offset, p.y() / p.z()};
  }
};

int channel_diff(viewer::Rgb a, viewer::Rgb b) {
  return std::max({std::abs(a.r - b.r), std::abs(a.g - b.g), std::abs(a.b - b.b)});
}
viewer::Rgb rgb_of(const json& a) {
  return {a[0].get<std::uint8_t>(), a[1].get<std::uint8_t>(), a[2].get<std::uint8_t>()};
}
viewer::Rgb parse_hex(const std::string& h) {
  const auto v = std::stoul(h.substr(1), nullptr, 16);
  return {static_cast<std::uint8_t>(v >> 16), static_cast<std::uint8_t>(v >> 8), static_cast<std::uint8_t>(v)};
}

constexpr int kTolerance = 12;  // per channel: anti-aliasing never reaches a disc's centre pixel

TEST(Render, StillShowsEachPanelsJointsWhereTheCameraProjectsThem) {
  const Fixture& f = fixture();
  const int k = std::min(f.entry.prime_frame, f.entry.n_frames - 1);
  const std::string out = f.dir + "/still.png";
  ASSERT_EQ(test::run_binary("render " + f.dataset + " --id " + f.entry.id + " --pred " + f.pred +
                                 " --method Shifted --frame " + std::to_string(k) + " --out " + out,
                             f.dir + "/still.log"),
            0)
      << test::read_text(f.dir + "/still.log");
  const viewer::Image img = viewer::read_png(out);
  const json side = test::read_json(out + ".json");
  ASSERT_EQ(side["panels"].size(), 2u);
  EXPECT_EQ(side["panels"][0]["method"], "Ground truth");
  EXPECT_EQ(side["panels"][1]["method"], "Shifted");
  EXPECT_EQ(side["id"], f.entry.id);
  EXPECT_EQ(side["frame"], k);
  EXPECT_EQ(side["prime_frame"], f.entry.prime_frame);
  const int pw = side["camera"]["panel_width"], ph = side["camera"]["panel_height"];
  EXPECT_EQ(pw, 480);
  EXPECT_EQ(ph, 480);
  ASSERT_EQ(img.width, 2 * pw);
  ASSERT_EQ(img.height, ph);
  ASSERT_EQ(side["image"]["width"], img.width);
  const SidecarCamera cam(side["camera"]);
  const viewer::Rgb bg = parse_hex(side["background"]);
  EXPECT_EQ(img.at(1, 1), bg) << "top-left corner";
  EXPECT_EQ(img.at(pw + 1, 1), bg) << "the second panel's top-left corner";

  const double radius = side["joint_radius_px"];
  const std::array<const eval::Motion*, 2> motions = {&f.gt, &f.shifted};
  const viewer::Rgb c0 = rgb_of(side["panels"][0]["joint_rgb"]), c1 = rgb_of(side["panels"][1]["joint_rgb"]);
  EXPECT_GT(channel_diff(c0, c1), 60) << "the methods' colours are apart";
  for (int p = 0; p < 2; ++p) {
    SCOPED_TRACE("panel " + std::to_string(p));
    const double ox = side["panels"][p]["x_offset"];
    EXPECT_EQ(ox, p * pw);
    const viewer::Rgb color = rgb_of(side["panels"][p]["joint_rgb"]);
    std::vector<Eigen::Vector2d> px;
    for (const Vec3& j : (*motions[p])[k]) px.push_back(cam.pixel(j, ox));
    // Pelvis, head, both wrists, both feet: the pixel under each is the method's joint colour.
    for (int j : {0, 15, 20, 21, 10, 11}) {
      const int x = static_cast<int>(std::floor(px[j].x())), y = static_cast<int>(std::floor(px[j].y()));
      ASSERT_GE(x, ox);
      ASSERT_LT(x, ox + pw);
      ASSERT_GE(y, 0);
      ASSERT_LT(y, ph);
      EXPECT_LE(channel_diff(img.at(x, y), color), kTolerance)
          << "joint " << j << " at (" << x << ", " << y << ") is " << int(img.at(x, y).r) << "," << int(img.at(x, y).g)
          << "," << int(img.at(x, y).b);
    }
    // And the joint colour is nowhere else: every pixel of it is on a disc around a projected joint.
    int on = 0, stray = 0;
    for (int y = 0; y < ph; ++y)
      for (int x = static_cast<int>(ox); x < ox + pw; ++x) {
        if (channel_diff(img.at(x, y), color) > kTolerance) continue;
        ++on;
        const Eigen::Vector2d c(x + 0.5, y + 0.5);
        bool near = false;
        for (const Eigen::Vector2d& q : px) near = near || (c - q).norm() <= radius + 1.5;
        if (!near) {
          if (stray < 5) ADD_FAILURE() << "joint-coloured pixel (" << x << ", " << y << ") away from every joint";
          ++stray;
        }
      }
    EXPECT_EQ(stray, 0);
    EXPECT_GE(on, 6 * 30) << "the discs are drawn";
    // The mirror image of the pelvis across the panel's middle, far from the body, is not a joint.
    const Eigen::Vector2d m(2 * ox + pw - px[0].x(), px[0].y());
    double nearest = 1e9;
    for (const Eigen::Vector2d& q : px) nearest = std::min(nearest, (m - q).norm());
    if (nearest > 3 * radius) {
      EXPECT_GT(channel_diff(img.at(static_cast<int>(m.x()), static_cast<int>(m.y())), color), kTolerance);
    }
  }
  // The ground truth shifted 0.3 m is drawn 0.3 m over: its pelvis is not where the ground truth's is.
  const Eigen::Vector2d a = cam.pixel(f.gt[k][0], 0), b = cam.pixel(f.shifted[k][0], 0);
  EXPECT_GT((a - b).norm(), 3 * radius);
}

TEST(Render, AShorterMotionHoldsItsLastFrame) {
  const Fixture& f = fixture();
  const std::string half = f.dir + "/pred-half";
  fs::create_directories(half);
  const std::size_t n = f.shifted.size() / 2;
  std::vector<float> flat;
  for (std::size_t t = 0; t < n; ++t)
    for (const Vec3& j : f.shifted[t])
      for (int c = 0; c < 3; ++c) flat.push_back(static_cast<float>(j[c]));
  write_npy_f32(half + "/" + f.entry.id + ".npy", {n, 22, 3}, flat.data());
  const int last = f.entry.n_frames - 1;
  const std::string out = f.dir + "/held.png";
  ASSERT_EQ(test::run_binary("render " + f.dataset + " --id " + f.entry.id + " --pred " + half + " --frame " +
                                 std::to_string(last) + " --out " + out,
                             f.dir + "/held.log"),
            0)
      << test::read_text(f.dir + "/held.log");
  const json side = test::read_json(out + ".json");
  ASSERT_EQ(side["panels"].size(), 2u);
  EXPECT_EQ(side["panels"][1]["method"], "pred-half");  // the folder's name
  EXPECT_EQ(side["panels"][1]["frames"], n);
  EXPECT_EQ(side["motion_frames"], f.entry.n_frames);
  const viewer::Image img = viewer::read_png(out);
  const SidecarCamera cam(side["camera"]);
  const viewer::Rgb color = rgb_of(side["panels"][1]["joint_rgb"]);
  const double ox = side["panels"][1]["x_offset"];
  for (int j : {0, 15, 20, 21, 10, 11}) {
    const Eigen::Vector2d p = cam.pixel(f.shifted[n - 1][j], ox);
    EXPECT_LE(channel_diff(img.at(static_cast<int>(p.x()), static_cast<int>(p.y())), color), kTolerance) << "joint " << j;
  }
}

TEST(Render, VideosHaveOneFramePerMotionFrameAt20FpsAndShowTheStill) {
  const Fixture& f = fixture();
  const int k = f.entry.n_frames / 2;
  const std::string args = "render " + f.dataset + " --id " + f.entry.id + " --pred " + f.pred + " --method Shifted";
  const std::string png = f.dir + "/mid.png";
  ASSERT_EQ(test::run_binary(args + " --frame " + std::to_string(k) + " --out " + png, f.dir + "/mid.log"), 0);
  const viewer::Image still = viewer::read_png(png);
  for (const std::string ext : {"mp4", "gif"}) {
    SCOPED_TRACE(ext);
    const std::string out = f.dir + "/video." + ext;
    ASSERT_EQ(test::run_binary(args + " --out " + out, out + ".log"), 0) << test::read_text(out + ".log");
    const viewer::VideoProbe v = viewer::probe_video(out);
    EXPECT_EQ(v.frames, f.entry.n_frames);
    EXPECT_NEAR(v.fps, 20, 1e-6);
    EXPECT_NEAR(v.duration_s, f.entry.n_frames / 20.0, 1e-6);
    EXPECT_EQ(v.width, 960);
    EXPECT_EQ(v.height, 480);
    EXPECT_EQ(v.codec, ext == "mp4" ? "h264" : "gif");
    if (ext == "mp4") {
      EXPECT_EQ(v.pix_fmt, "yuv420p");
    }
    const json side = test::read_json(out + ".json");
    EXPECT_EQ(side["frames"], f.entry.n_frames);
    EXPECT_EQ(side["fps"], 20);
    EXPECT_EQ(test::read_text(png + ".json").find("\"K\""), test::read_text(out + ".json").find("\"K\""));
    // The video's frame k is the still of frame k, up to the codec's loss: a few pixels differ much
    // (chroma subsampling at thin lines), against many for frame 0 (the figure moved).
    auto far_pixels = [&](const viewer::Image& a) {
      EXPECT_EQ(a.width, still.width);
      EXPECT_EQ(a.height, still.height);
      long n = 0;
      for (int y = 0; y < std::min(a.height, still.height); ++y)
        for (int x = 0; x < std::min(a.width, still.width); ++x) n += channel_diff(a.at(x, y), still.at(x, y)) > 64;
      return n;
    };
    const long same = far_pixels(viewer::read_video_frame(out, k));
    const long other = far_pixels(viewer::read_video_frame(out, 0));
    EXPECT_LT(same, 150);
    EXPECT_GT(other, 4 * same + 300);
  }
  // No temp file is left beside the outputs.
  for (const auto& e : fs::directory_iterator(f.dir))
    EXPECT_EQ(e.path().filename().string().find(".tmp-"), std::string::npos) << e.path();
}

TEST(Render, BadInputIsNamedAndTheRenderGoesOnWithoutTheBadPanel) {
  const Fixture& f = fixture();
  const std::string d = f.dir + "/bad";
  fs::create_directories(d);
  const std::string base = "render " + f.dataset + " --frame 0";

  // An unknown id: 65, naming the id and DATASET/index.json; nothing written.
  EXPECT_EQ(test::run_binary(base + " --id no_such_sequence --out " + d + "/a.png", d + "/a.log"), 65);
  std::string log = test::read_text(d + "/a.log");
  EXPECT_TRUE(test::contains(log, "no_such_sequence")) << log;
  EXPECT_TRUE(test::contains(log, f.dataset + "/index.json")) << log;
  EXPECT_FALSE(fs::exists(d + "/a.png"));

  // A bad --out extension: 64.
  EXPECT_EQ(test::run_binary(base + " --id " + f.entry.id + " --out " + d + "/b.avi", d + "/b.log"), 64);
  EXPECT_TRUE(test::contains(test::read_text(d + "/b.log"), "b.avi"));
  EXPECT_FALSE(fs::exists(d + "/b.avi"));

  // A missing folder, a folder without the id's file, a malformed file: each named, its panel
  // left out, the render written with the others, exit 65.
  const std::string empty = d + "/empty", bad = d + "/malformed";
  fs::create_directories(empty);
  fs::create_directories(bad);
  const std::vector<float> wrong(10 * 21 * 3, 0.f);
  write_npy_f32(bad + "/" + f.entry.id + ".npy", {10, 21, 3}, wrong.data());
  const std::string out = d + "/c.png";
  EXPECT_EQ(test::run_binary(base + " --id " + f.entry.id + " --pred " + d + "/missing --pred " + empty + " --pred " +
                                 bad + " --method Bad --pred " + f.pred + " --method Shifted --out " + out,
                             d + "/c.log"),
            65);
  log = test::read_text(d + "/c.log");
  EXPECT_TRUE(test::contains(log, d + "/missing")) << log;
  EXPECT_TRUE(test::contains(log, empty + "/" + f.entry.id + ".npy")) << log;
  EXPECT_TRUE(test::contains(log, bad + "/" + f.entry.id + ".npy")) << log;
  EXPECT_TRUE(test::contains(log, "(T, 22, 3)")) << log;
  ASSERT_TRUE(fs::exists(out));
  const json side = test::read_json(out + ".json");
  ASSERT_EQ(side["panels"].size(), 2u);
  EXPECT_EQ(side["panels"][0]["method"], "Ground truth");
  EXPECT_EQ(side["panels"][1]["method"], "Shifted");
  EXPECT_EQ(viewer::read_png(out).width, 2 * 480);

  // --frame beyond the motion: 64.
  EXPECT_EQ(test::run_binary("render " + f.dataset + " --id " + f.entry.id + " --frame 100000 --out " + d + "/e.png",
                             d + "/e.log"),
            64);
}

}  // namespace render_test
}  // namespace pr
