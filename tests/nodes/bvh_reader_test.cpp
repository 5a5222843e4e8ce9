// bvh_reader: parsing, FK conventions, the 22-joint mapping, units, the gaze proxy, and errors
// (synthetic files), plus checks on the bundled Bandai-Namco and CMU recordings.
#include "nodes/bvh_reader.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <functional>
#include <sstream>

#include "nodes/io/csv.hpp"
#include "nodes/readers/bvh.hpp"
#include "util/test_util.hpp"

namespace pr {
namespace bvh_reader_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

using test::data_dir;
using test::has_data;

constexpr double kRad = 180.0 / M_PI;

std::string bandai_dir() { return data_dir() + "/mocap/bandai/dataset-1/data"; }
std::string cmu_file(int i) { return fmt::format("{}/mocap/cmu/131_0{}.bvh", data_dir(), i); }

std::vector<Recording> open(const std::string& path, const std::string& scale = {}) {
  Params p;
  p.set("path", path);
  if (!scale.empty()) p.set("scale", scale);
  return open_bvh(p);
}

struct Read {
  StreamInfo info;
  std::vector<BodySample> body;
  std::vector<PoseSample> pose;
  std::vector<GazeSample> gaze;
  std::vector<ErrorReport> errors;
  bool eos_last = false;
};

Read read(Recording& rec) {
  auto envs = test::read_all(rec);
  Read r;
  r.info = rec.info;
  r.body = test::samples<BodyBatch>(envs);
  r.pose = test::samples<PoseBatch>(envs);
  r.gaze = test::samples<GazeSampleBatch>(envs);
  for (const auto* e : test::payloads<ErrorReport>(envs)) r.errors.push_back(*e);
  r.eos_last = !envs.empty() && envs.back().type() == MsgType::kEndOfStream;
  // Envelopes of a stream come in time order (the merger orders sources by t_capture).
  for (std::size_t i = 1; i < envs.size(); ++i)
    if (envs[i].type() != MsgType::kEndOfStream) {
      EXPECT_GE(envs[i].header.t_capture, envs[i - 1].header.t_capture);
    }
  return r;
}

Read read_file(const std::string& path, const std::string& scale = {}) {
  auto recs = open(path, scale);
  EXPECT_EQ(recs.size(), 1u);
  return read(recs.at(0));
}

double min_foot_y(const BodyPose& j) { return std::min({j[7].y(), j[8].y(), j[10].y(), j[11].y()}); }
double pelvis_speed(const BodySample& a, const BodySample& b) {
  return (b.joints[0] - a.joints[0]).norm() / ns_to_s(b.t - a.t);
}
// Forward from the feet (ankle → toe), independent of which side is called left.
Vec3 feet_forward(const BodyPose& j) {
  Vec3 f = (j[10] - j[7]) + (j[11] - j[8]);
  f.y() = 0;
  return f.normalized();
}

// --- Synthetic files ------------------------------------------------------------------------------

struct SynJoint {
  const char* name;
  int parent;
  Vec3 offset;
};

// A Bandai-named 22-joint skeleton (root 6 channels, others Z X Y rotations), offsets in cm.
const std::vector<SynJoint>& bandai_like() {
  static const std::vector<SynJoint> j = {
      {"joint_Root", -1, {0, 0, 0}},   {"Hips", 0, {0, 95, 0}},         {"Spine", 1, {0, 15, 0}},
      {"Chest", 2, {0, 10, 0}},        {"Neck", 3, {0, 20, 0}},         {"Head", 4, {0, 8, 0}},
      {"Shoulder_L", 3, {3, 18, 0}},   {"UpperArm_L", 6, {15, 0, 0}},   {"LowerArm_L", 7, {0, -28, 0}},
      {"Hand_L", 8, {0, -25, 0}},      {"Shoulder_R", 3, {-3, 18, 0}},  {"UpperArm_R", 10, {-15, 0, 0}},
      {"LowerArm_R", 11, {0, -28, 0}}, {"Hand_R", 12, {0, -25, 0}},     {"UpperLeg_L", 1, {10, -5, 0}},
      {"LowerLeg_L", 14, {0, -42, 0}}, {"Foot_L", 15, {0, -42, 0}},     {"Toes_L", 16, {0, -5, 14}},
      {"UpperLeg_R", 1, {-10, -5, 0}}, {"LowerLeg_R", 18, {0, -42, 0}}, {"Foot_R", 19, {0, -42, 0}},
      {"Toes_R", 20, {0, -5, 14}}};
  return j;
}

// Same shape, Mixamo names: not a known set, so it needs scale= and the structural mapping.
const std::vector<SynJoint>& mixamo_like() {
  static const std::vector<SynJoint> j = {
      {"mixamorig:Hips", -1, {0, 95, 0}},          {"mixamorig:Spine", 0, {0, 10, 0}},
      {"mixamorig:Spine1", 1, {0, 10, 0}},         {"mixamorig:Spine2", 2, {0, 10, 0}},
      {"mixamorig:Neck", 3, {0, 15, 0}},           {"mixamorig:Head", 4, {0, 8, 0}},
      {"mixamorig:LeftShoulder", 3, {5, 12, 0}},   {"mixamorig:LeftArm", 6, {12, 0, 0}},
      {"mixamorig:LeftForeArm", 7, {0, -28, 0}},   {"mixamorig:LeftHand", 8, {0, -25, 0}},
      {"mixamorig:RightShoulder", 3, {-5, 12, 0}}, {"mixamorig:RightArm", 10, {-12, 0, 0}},
      {"mixamorig:RightForeArm", 11, {0, -28, 0}}, {"mixamorig:RightHand", 12, {0, -25, 0}},
      {"mixamorig:LeftUpLeg", 0, {10, -5, 0}},     {"mixamorig:LeftLeg", 14, {0, -42, 0}},
      {"mixamorig:LeftFoot", 15, {0, -42, 0}},     {"mixamorig:LeftToeBase", 16, {0, -5, 14}},
      {"mixamorig:RightUpLeg", 0, {-10, -5, 0}},   {"mixamorig:RightLeg", 18, {0, -42, 0}},
      {"mixamorig:RightFoot", 19, {0, -42, 0}},    {"mixamorig:RightToeBase", 20, {0, -5, 14}}};
  return j;
}

int n_values(const std::vector<SynJoint>& joints) { return 6 + 3 * (static_cast<int>(joints.size()) - 1); }

std::string hierarchy(const std::vector<SynJoint>& joints) {
  std::string out = "HIERARCHY\n";
  std::function<void(int, int)> emit = [&](int i, int depth) {
    std::string ind(2 * depth, ' ');
    const auto& j = joints[i];
    out += fmt::format("{}{} {}\n{}{{\n", ind, j.parent < 0 ? "ROOT" : "JOINT", j.name, ind);
    out += fmt::format("{}  OFFSET {} {} {}\n", ind, j.offset.x(), j.offset.y(), j.offset.z());
    out +=
        j.parent < 0
            ? fmt::format("{}  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n", ind)
            : fmt::format("{}  CHANNELS 3 Zrotation Xrotation Yrotation\n", ind);
    bool leaf = true;
    for (std::size_t c = 0; c < joints.size(); ++c)
      if (joints[c].parent == i) {
        leaf = false;
        emit(static_cast<int>(c), depth + 1);
      }
    if (leaf) out += fmt::format("{}  End Site\n{}  {{\n{}    OFFSET 0 5 0\n{}  }}\n", ind, ind, ind, ind);
    out += ind + "}\n";
  };
  emit(0, 0);
  return out;
}

// A standing frame at root position (0, y, z) cm: zero rotations.
std::string still_line(const std::vector<SynJoint>& joints, double root_y = 0, double root_z = 0) {
  std::string line = fmt::format("0 {} {} 0 0 0", root_y, root_z);
  for (int i = 6; i < n_values(joints); ++i) line += " 0";
  return line;
}

std::string synthetic(const std::vector<SynJoint>& joints, long long declared,
                      const std::vector<std::string>& lines, const char* frame_time = "0.0333333") {
  std::string out = hierarchy(joints);
  out += fmt::format("MOTION\nFrames: {}\nFrame Time: {}\n", declared, frame_time);
  for (const auto& l : lines) out += l + "\n";
  return out;
}

std::size_t count_lines(const std::string& text) {
  return static_cast<std::size_t>(std::count(text.begin(), text.end(), '\n'));
}

// --- FK conventions ---------------------------------------------------------------------------------

TEST(BvhParse, RotationChannelsComposeLeftToRightInDegrees) {
  // Zrotation then Xrotation: R = Rz(90)·Rx(90). The child offset (1,0,0) goes to (0,1,0) under
  // that order; the opposite order (Rx·Rz) would give (0,0,1).
  std::istringstream in(
      "HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation "
      "Yrotation\n"
      " JOINT b\n {\n  OFFSET 1 0 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n"
      "  End Site\n  {\n   OFFSET 1 0 0\n  }\n }\n}\nMOTION\nFrames: 1\nFrame Time: 0.01\n");
  bvh::Header h = bvh::parse_header(in, "mem.bvh");
  ASSERT_EQ(h.skeleton.joints.size(), 2u);
  EXPECT_EQ(h.skeleton.n_values, 9);
  EXPECT_EQ(h.frames, 1);
  EXPECT_DOUBLE_EQ(h.frame_time, 0.01);
  EXPECT_EQ(h.motion_line, 19u);
  std::vector<double> v = {1, 2, 3, 90, 90, 0, 0, 0, 0};
  bvh::Fk fk;
  bvh::forward_kinematics(h.skeleton, v.data(), 1.0, fk);
  EXPECT_TRUE(fk.p[0].isApprox(Vec3(1, 2, 3)));  // position channels replace the root offset
  EXPECT_LT((fk.p[1] - Vec3(1, 3, 3)).norm(), 1e-12) << fk.p[1].transpose();
  // A child rotation composes after its parent's: global R_b = R_a·R_b,local.
  v = {0, 0, 0, 0, 0, 90, 90, 0, 0};
  bvh::forward_kinematics(h.skeleton, v.data(), 2.0, fk);
  Vec3 expect = Eigen::AngleAxisd(M_PI / 2, Vec3::UnitY()) *
                (Eigen::AngleAxisd(M_PI / 2, Vec3::UnitZ()) * Vec3::UnitX());
  EXPECT_LT((fk.R[1] * Vec3::UnitX() - expect).norm(), 1e-12);
  EXPECT_LT((fk.p[1] - Vec3(0, 0, -2)).norm(), 1e-12)
      << fk.p[1].transpose();  // offset scaled, rotated by R_a
}

TEST(BvhParse, PositionChannelsOnEveryJointReplaceOffsets) {
  // Bandai style: a child with position channels uses them instead of its OFFSET.
  std::istringstream in(
      "HIERARCHY\r\nROOT a\r\n{\r\n OFFSET 0 0 0\r\n CHANNELS 3 Xposition Yposition Zposition\r\n"
      " JOINT b\r\n {\r\n  OFFSET 5 0 0\r\n  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation "
      "Yrotation\r\n"
      "  End Site\r\n  {\r\n   OFFSET 0 0 0\r\n  }\r\n }\r\n}\r\nMOTION\r\nFrames: 1\r\nFrame Time: "
      ".0083333\r\n");
  bvh::Header h = bvh::parse_header(in, "crlf.bvh");
  EXPECT_DOUBLE_EQ(h.frame_time, 0.0083333);
  std::vector<double> v = {0, 0, 0, 1, 2, 3, 0, 0, 0};
  bvh::Fk fk;
  bvh::forward_kinematics(h.skeleton, v.data(), 1.0, fk);
  EXPECT_TRUE(fk.p[1].isApprox(Vec3(1, 2, 3)));
}

TEST(BvhParse, MotionLineErrors) {
  std::vector<double> v;
  EXPECT_NO_THROW(bvh::parse_motion_line("1 2\t3 \r", 3, v, "f.bvh:9"));
  EXPECT_EQ(v, (std::vector<double>{1, 2, 3}));
  try {
    bvh::parse_motion_line("1 2", 3, v, "f.bvh:9");
    FAIL();
  } catch (const DataError& e) {
    EXPECT_EQ(e.where(), "f.bvh:9");
    EXPECT_NE(std::string(e.what()).find("2 values, expected 3"), std::string::npos) << e.what();
  }
  try {
    bvh::parse_motion_line("1 nan 3", 3, v, "f.bvh:10");
    FAIL();
  } catch (const DataError& e) {
    EXPECT_NE(std::string(e.what()).find("f.bvh:10: motion value 2 is not finite"), std::string::npos)
        << e.what();
  }
  EXPECT_THROW(bvh::parse_motion_line("1 inf 3", 3, v, "x"), DataError);
  EXPECT_THROW(bvh::parse_motion_line("1 2 3 4", 3, v, "x"), DataError);
  EXPECT_THROW(bvh::parse_motion_line("1 2 x", 3, v, "x"), DataError);
}

// --- Synthetic files through open_bvh -------------------------------------------------------------

TEST(BvhReader, SyntheticBandaiSkeletonReadsAllStreams) {
  auto dir = test::temp_dir("bvh_syn_ok");
  std::string path = dir + "/walk.bvh";
  std::vector<std::string> lines;
  for (int k = 0; k < 10; ++k) lines.push_back(still_line(bandai_like(), 0, 3.0 * k));  // 0.9 m/s along +Z
  test::write_text(path, synthetic(bandai_like(), 10, lines));
  auto r = read_file(path);
  EXPECT_EQ(r.info.dataset, "bandai");
  EXPECT_EQ(r.info.recording, "walk");
  EXPECT_EQ(r.info.source, path);
  EXPECT_EQ(r.info.world_up, 'y');
  EXPECT_TRUE(r.info.has_pose && r.info.has_gaze && r.info.has_body);
  EXPECT_FALSE(r.info.has_objects);
  EXPECT_EQ(r.info.device_T_gaze, Pose{});
  EXPECT_NE(r.info.notes.find("gaze proxy"), std::string::npos);
  EXPECT_TRUE(r.errors.empty());
  EXPECT_TRUE(r.eos_last);
  ASSERT_EQ(r.body.size(), 10u);
  ASSERT_EQ(r.pose.size(), 10u);
  ASSERT_EQ(r.gaze.size(), 10u);
  for (int k = 0; k < 10; ++k) {
    TimeNs t = std::llround(k * 0.0333333 * 1e9);
    EXPECT_EQ(r.body[k].t, t);
    EXPECT_EQ(r.pose[k].t, t);
    EXPECT_EQ(r.gaze[k].t, t);
    EXPECT_EQ(r.gaze[k].dir, Vec3::UnitZ());
    EXPECT_TRUE(std::isnan(r.gaze[k].depth_m));
  }
  const BodyPose& j = r.body[0].joints;
  // Table mapping, cm → m: pelvis = Hips, spine2 = mid(Spine, Chest), wrists = Hand_*.
  EXPECT_TRUE(j[0].isApprox(Vec3(0, 0.95, 0)));
  EXPECT_TRUE(j[3].isApprox(Vec3(0, 1.10, 0)));
  EXPECT_TRUE(j[6].isApprox(Vec3(0, 1.15, 0)));
  EXPECT_TRUE(j[9].isApprox(Vec3(0, 1.20, 0)));
  EXPECT_TRUE(j[15].isApprox(Vec3(0, 1.48, 0)));
  EXPECT_TRUE(j[20].isApprox(Vec3(0.18, 0.85, 0))) << j[20].transpose();
  EXPECT_TRUE(j[21].isApprox(Vec3(-0.18, 0.85, 0)));
  EXPECT_TRUE(j[10].isApprox(Vec3(0.10, 0.01, 0.14))) << j[10].transpose();  // left_foot = Toes_L
  EXPECT_TRUE(r.body[9].joints[0].isApprox(Vec3(0, 0.95, 0.27)));
  // Head camera: at the Head joint, looking +Z (body forward), X = left, Y = up.
  const Pose& cam = r.pose[0].world_T_device;
  EXPECT_TRUE(cam.t.isApprox(j[15]));
  EXPECT_LT((cam.q * Vec3::UnitZ() - Vec3::UnitZ()).norm(), 1e-9);
  EXPECT_LT((cam.q * Vec3::UnitX() - Vec3::UnitX()).norm(), 1e-9);
  EXPECT_LT((cam.q * Vec3::UnitY() - Vec3::UnitY()).norm(), 1e-9);
}

TEST(BvhReader, HeadCameraFollowsHeadRotation) {
  // Turning the Head joint 90° about Y (yaw to the left) turns the camera forward from +Z to +X.
  auto dir = test::temp_dir("bvh_syn_yaw");
  std::string path = dir + "/yaw.bvh";
  const auto& J = bandai_like();
  int head = 5;
  std::vector<std::string> lines;
  for (int k = 0; k < 10; ++k) {
    std::vector<double> v(n_values(J), 0.0);
    if (k == 9) v[6 + 3 * (head - 1) + 2] = 90;  // Head's Yrotation (channels Z X Y)
    std::string l;
    for (double x : v) l += fmt::format("{} ", x);
    lines.push_back(l);
  }
  test::write_text(path, synthetic(J, 10, lines));
  auto r = read_file(path);
  ASSERT_EQ(r.pose.size(), 10u);
  // f_loc is the mean over all ten frames (nine straight, one turned): normalize(9·Z − X).
  Vec3 f_loc = Vec3(-1, 0, 9).normalized();
  EXPECT_LT((r.pose[0].world_T_device.q * Vec3::UnitZ() - f_loc).norm(), 1e-9);
  Vec3 z9 = r.pose[9].world_T_device.q * Vec3::UnitZ();
  EXPECT_LT((z9 - Vec3(f_loc.z(), 0, -f_loc.x())).norm(), 1e-9) << z9.transpose();
  EXPECT_LT((r.pose[9].world_T_device.q * Vec3::UnitY() - Vec3::UnitY()).norm(), 1e-9);
}

TEST(BvhReader, FolderListsBvhFilesSorted) {
  auto dir = test::temp_dir("bvh_folder");
  std::vector<std::string> lines(3, still_line(bandai_like()));
  test::write_text(dir + "/b.bvh", synthetic(bandai_like(), 3, lines));
  test::write_text(dir + "/a.bvh", synthetic(bandai_like(), 3, lines));
  test::write_text(dir + "/notes.txt", "not a bvh");
  auto recs = open(dir);
  ASSERT_EQ(recs.size(), 2u);
  EXPECT_EQ(recs[0].info.recording, "a");
  EXPECT_EQ(recs[1].info.recording, "b");
  EXPECT_EQ(recs[0].sources.size(), 3u);
  // Comma list: a folder and a file.
  recs = open(dir + "," + dir + "/a.bvh");
  EXPECT_EQ(recs.size(), 3u);
  EXPECT_THROW(open(dir + "/missing.bvh"), ConfigError);
  EXPECT_THROW(open(test::temp_dir("bvh_empty")), ConfigError);
  Params p;
  p.set("path", dir);
  p.set("fps", "30");
  EXPECT_THROW(open_bvh(p), ConfigError);  // unknown parameter
  EXPECT_THROW(open(dir, "-1"), ConfigError);
}

TEST(BvhReader, UnknownSkeletonNeedsScale) {
  auto dir = test::temp_dir("bvh_mixamo");
  std::string path = dir + "/mixamo.bvh";
  std::vector<std::string> lines(3, still_line(mixamo_like(), 95));  // the root's position channels
  test::write_text(path, synthetic(mixamo_like(), 3, lines));
  try {
    open(path);
    FAIL() << "expected ConfigError";
  } catch (const ConfigError& e) {
    EXPECT_NE(std::string(e.what()).find("scale="), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find(path), std::string::npos) << e.what();
  }
  auto r = read_file(path, "0.01");
  EXPECT_EQ(r.info.dataset, "bvh");
  ASSERT_EQ(r.body.size(), 3u);
  const BodyPose& j = r.body[0].joints;
  EXPECT_TRUE(j[0].isApprox(Vec3(0, 0.95, 0)));
  EXPECT_TRUE(j[3].isApprox(Vec3(0, 1.05, 0)));         // spine1 = Spine
  EXPECT_TRUE(j[6].isApprox(Vec3(0, 1.15, 0)));         // spine2 = Spine1
  EXPECT_TRUE(j[9].isApprox(Vec3(0, 1.25, 0)));         // spine3 = Spine2 (collars branch)
  EXPECT_TRUE(j[13].isApprox(Vec3(0.05, 1.37, 0)));     // left_collar = LeftShoulder
  EXPECT_TRUE(j[16].isApprox(Vec3(0.17, 1.37, 0)));     // left_shoulder = LeftArm
  EXPECT_TRUE(j[20].isApprox(Vec3(0.17, 0.84, 0)));     // left_wrist = LeftHand
  EXPECT_TRUE(j[10].isApprox(Vec3(0.10, 0.01, 0.14)));  // left_foot = LeftToeBase
}

TEST(BvhReader, HeaderErrorsNameFileAndLine) {
  auto dir = test::temp_dir("bvh_bad_header");
  std::string good = synthetic(bandai_like(), 1, {still_line(bandai_like())});
  struct Case {
    const char* name;
    std::string from, to;
    const char* token;  // the offending token inside `to`
    const char* message;
  };
  std::vector<Case> cases = {
      {"channel", "CHANNELS 3 Zrotation Xrotation Yrotation", "CHANNELS 3 Zrotation Wrotation Yrotation",
       "Wrot", "unknown channel 'Wrotation'"},
      {"brace", "JOINT Spine\n    {", "JOINT Spine\n    (", "(", "expected '{'"},
      {"offset", "OFFSET 0 95 0", "OFFSET 0 nan 0", "nan", "not a finite number"},
      {"frames", "Frames: 1", "Frames: many", "many", "not an integer"},
      {"time", "Frame Time: 0.0333333", "Frame Time: 0", "0", "not positive"},
  };
  for (const auto& c : cases) {
    std::string text = good;
    auto at = text.find(c.from);
    ASSERT_NE(at, std::string::npos) << c.name;
    text.replace(at, c.from.size(), c.to);
    std::string path = fmt::format("{}/{}.bvh", dir, c.name);
    test::write_text(path, text);
    std::size_t line = count_lines(text.substr(0, at + c.to.find(c.token))) + 1;
    try {
      open(path);
      FAIL() << c.name << ": expected DataError";
    } catch (const DataError& e) {
      EXPECT_EQ(e.where(), fmt::format("{}:{}", path, line)) << c.name << ": " << e.what();
      EXPECT_NE(std::string(e.what()).find(c.message), std::string::npos) << c.name << ": " << e.what();
    }
  }
  std::string path = dir + "/cut.bvh";
  test::write_text(path, good.substr(0, good.find("MOTION") - 20));
  EXPECT_THROW(open(path), DataError);
  test::write_text(path, "");
  EXPECT_THROW(open(path), DataError);
}

TEST(BvhReader, BadMotionLinesAreReportedInBand) {
  auto dir = test::temp_dir("bvh_bad_motion");
  const auto& J = bandai_like();
  std::string path = dir + "/bad.bvh";
  std::vector<std::string> lines;
  for (int k = 0; k < 6; ++k) lines.push_back(still_line(J, 0, k));
  lines[2].replace(lines[2].find(" 0 0 0"), 6, " 0 nan 0");  // non-finite value
  lines[4] = lines[4].substr(0, lines[4].rfind(' '));        // one value short
  std::string text = synthetic(J, 6, lines);
  test::write_text(path, text);
  std::size_t first_motion = count_lines(text.substr(0, text.find("Frame Time"))) + 2;

  auto r = read_file(path);
  ASSERT_EQ(r.body.size(), 4u);
  ASSERT_EQ(r.pose.size(), 4u);
  ASSERT_EQ(r.errors.size(), 2u);
  EXPECT_EQ(r.errors[0].where, fmt::format("{}:{}", path, first_motion + 2));
  EXPECT_NE(r.errors[0].message.find("not finite"), std::string::npos) << r.errors[0].message;
  EXPECT_EQ(r.errors[1].where, fmt::format("{}:{}", path, first_motion + 4));
  EXPECT_NE(r.errors[1].message.find("values, expected"), std::string::npos) << r.errors[1].message;
  EXPECT_EQ(r.errors[0].node, "bvh_reader");
  EXPECT_FALSE(r.errors[0].fatal);
  // Skipped lines keep their time slot: the frames left are 0, 1, 3, 5.
  EXPECT_EQ(r.body[2].t, std::llround(3 * 0.0333333 * 1e9));
  EXPECT_EQ(r.body[3].t, std::llround(5 * 0.0333333 * 1e9));
  EXPECT_TRUE(r.eos_last);
}

// Found by the bvh harness's long run stalling: a few-KB file declaring a million frames made
// the reader reserve room for all of them (608 MB; under ASan 12 s per input, zeroed and freed).
// The room is now bounded by what the file's bytes can hold, and the frames still all come.
TEST(BvhReader, AFrameCountLargerThanTheFileCanHoldReservesNoMoreThanTheFileHolds) {
  auto dir = test::temp_dir("bvh_declared_million");
  const auto& J = bandai_like();
  std::vector<std::string> lines;
  for (int k = 0; k < 3; ++k) lines.push_back(still_line(J, 0, k));
  const std::string path = dir + "/declares-a-million.bvh";
  const std::string text = synthetic(J, 1'000'000, lines);
  test::write_text(path, text);
  const bvh::Header h = bvh::read_header(path);
  ASSERT_EQ(h.frames, 1'000'000);
  const bvh::Motion m = bvh::read_motion(h, bvh::map_joints(h.skeleton, path), 0.01);
  EXPECT_EQ(m.frames.size(), 3u);
  EXPECT_LE(m.frames.capacity(), text.size() / (2 * static_cast<std::size_t>(n_values(J))) + 1);
}

TEST(BvhReader, TruncatedAndOverlongFiles) {
  auto dir = test::temp_dir("bvh_truncated");
  const auto& J = bandai_like();
  std::vector<std::string> lines;
  for (int k = 0; k < 3; ++k) lines.push_back(still_line(J, 0, k));
  std::string path = dir + "/short.bvh";
  std::string text = synthetic(J, 5, lines);
  test::write_text(path, text);
  auto r = read_file(path);
  EXPECT_EQ(r.body.size(), 3u);
  ASSERT_EQ(r.errors.size(), 1u);
  EXPECT_EQ(r.errors[0].where, fmt::format("{}:{}", path, count_lines(text) + 1));
  EXPECT_NE(r.errors[0].message.find("truncated: 3 of 5"), std::string::npos) << r.errors[0].message;
  EXPECT_TRUE(r.eos_last);

  // A file cut in the middle of its last line: that line is short, then the file is truncated.
  path = dir + "/cut.bvh";
  text = synthetic(J, 3, lines);
  text.resize(text.size() - 20);
  test::write_text(path, text);
  r = read_file(path);
  EXPECT_EQ(r.body.size(), 2u);
  ASSERT_EQ(r.errors.size(), 1u);
  EXPECT_NE(r.errors[0].message.find("values, expected"), std::string::npos);

  path = dir + "/long.bvh";
  text = synthetic(J, 2, lines);
  test::write_text(path, text);
  r = read_file(path);
  EXPECT_EQ(r.body.size(), 2u);
  ASSERT_EQ(r.errors.size(), 1u);
  EXPECT_EQ(r.errors[0].where, fmt::format("{}:{}", path, count_lines(text)));
  EXPECT_NE(r.errors[0].message.find("more motion lines"), std::string::npos);

  // No motion lines at all: a stream with no samples, and the truncation reported.
  path = dir + "/empty_motion.bvh";
  test::write_text(path, synthetic(J, 4, {}));
  r = read_file(path);
  EXPECT_TRUE(r.body.empty());
  ASSERT_EQ(r.errors.size(), 1u);
  EXPECT_TRUE(r.eos_last);
}

// --- Real data ----------------------------------------------------------------------------------------

TEST(BvhRealData, SkeletonsMapByTableAndStructurally) {
  if (!has_data()) GTEST_SKIP() << "no data at " << data_dir();
  for (const std::string& f : {bandai_dir() + "/dataset-1_walk_normal_001.bvh", cmu_file(1)}) {
    bvh::Header h = bvh::read_header(f);
    bvh::JointMap table = bvh::map_joints(h.skeleton, f);
    bvh::JointMap structural = bvh::map_joints_structural(h.skeleton, f);
    EXPECT_NE(table.kind, bvh::Kind::kOther) << f;
    EXPECT_EQ(table.src, structural.src) << f;
    EXPECT_EQ(table.head, structural.head) << f;
  }
  bvh::Header h = bvh::read_header(cmu_file(1));
  EXPECT_EQ(h.skeleton.joints.size(), 31u);
  EXPECT_EQ(h.frames, 994);
}

TEST(BvhRealData, EveryBandaiFileParses) {
  if (!has_data()) GTEST_SKIP() << "no data at " << data_dir();
  auto recs = open(bandai_dir());
  ASSERT_GE(recs.size(), 170u);
  int standing_files = 0;
  std::vector<double> fwd0_z, pelvis0;
  long long frames = 0, chirality_ok = 0, chirality_n = 0;
  for (auto& rec : recs) {
    SCOPED_TRACE(rec.info.source);
    bvh::Header h = bvh::read_header(rec.info.source);
    auto r = read(rec);
    EXPECT_EQ(r.info.dataset, "bandai");
    EXPECT_TRUE(r.errors.empty()) << (r.errors.empty() ? "" : r.errors[0].message);
    ASSERT_EQ(r.body.size(), static_cast<std::size_t>(h.frames));
    ASSERT_EQ(r.pose.size(), r.body.size());
    ASSERT_EQ(r.gaze.size(), r.body.size());
    EXPECT_EQ(std::lround(1.0 / h.frame_time), 30);
    ASSERT_GE(r.body.size(), 2u);
    EXPECT_EQ(r.body[0].t, 0);
    for (std::size_t i = 1; i < r.body.size(); ++i) {
      ASSERT_GT(r.body[i].t, r.body[i - 1].t);
      ASSERT_GT(r.pose[i].t, r.pose[i - 1].t);
      ASSERT_GT(r.gaze[i].t, r.gaze[i - 1].t);
      EXPECT_NEAR(ns_to_s(r.body[i].t - r.body[i - 1].t), 1.0 / 30, 1e-6);
    }
    frames += static_cast<long long>(r.body.size());
    // The floor: the lowest foot joint of the clip lies just above y = 0 (joints sit inside the foot).
    double floor = 1e9;
    for (const auto& s : r.body) floor = std::min(floor, min_foot_y(s.joints));
    EXPECT_GT(floor, -0.02);
    EXPECT_LT(floor, 0.08);
    // A standing frame (upright within 15°, pelvis still): the tallest one. The Head joint is the
    // skull base, ~0.15-0.25 m below the top of the head, so a 1.5-1.9 m person gives 1.25-1.8 m.
    int best = -1;
    for (std::size_t i = 1; i < r.body.size(); ++i)
      if (bvh::is_upright(r.body[i].joints, 15) && pelvis_speed(r.body[i - 1], r.body[i]) < 0.1 &&
          (best < 0 || r.body[i].joints[15].y() > r.body[best].joints[15].y()))
        best = static_cast<int>(i);
    if (best >= 0) {
      ++standing_files;
      const BodyPose& j = r.body[best].joints;
      EXPECT_GT(j[15].y() - min_foot_y(j), 1.25);
      EXPECT_LT(j[15].y() - min_foot_y(j), 1.8);
      EXPECT_LT(min_foot_y(j) - floor, 0.05);  // standing on the floor
    }
    // Never mirrored: the left-minus-right body forward agrees with where the feet point.
    for (const auto& s : r.body) {
      ++chirality_n;
      chirality_ok += bvh::body_forward(s.joints).dot(feet_forward(s.joints)) > 0;
    }
    // Left joints at +X when the body faces +Z at frame 0.
    const BodyPose& j0 = r.body[0].joints;
    fwd0_z.push_back(feet_forward(j0).z());
    pelvis0.push_back(j0[0].y());
    if (feet_forward(j0).z() > std::cos(45 / kRad)) {
      EXPECT_GT(j0[1].x(), j0[2].x());    // hips
      EXPECT_GT(j0[16].x(), j0[17].x());  // shoulders
      EXPECT_GT(j0[13].x(), j0[14].x());  // collars (knees may cross: "feminine" style)
    }
  }
  EXPECT_GE(standing_files, 30);
  EXPECT_GT(static_cast<double>(chirality_ok) / chirality_n, 0.95);
  std::sort(fwd0_z.begin(), fwd0_z.end());
  std::sort(pelvis0.begin(), pelvis0.end());
  EXPECT_GT(fwd0_z[fwd0_z.size() / 2], 0.9);             // the set faces +Z at frame 0
  EXPECT_NEAR(pelvis0[pelvis0.size() / 2], 0.92, 0.05);  // Hips ≈ 93 cm
  std::printf("bandai: %zu files, %lld frames, %d with a standing frame, chirality %.3f\n", recs.size(),
              frames, standing_files, static_cast<double>(chirality_ok) / chirality_n);
}

TEST(BvhRealData, CmuUnitsRateAndOrientation) {
  if (!has_data()) GTEST_SKIP() << "no data at " << data_dir();
  const long long expected_frames[] = {994, 1247, 1102};
  for (int i = 1; i <= 3; ++i) {
    SCOPED_TRACE(cmu_file(i));
    auto r = read_file(cmu_file(i));
    EXPECT_EQ(r.info.dataset, "cmu");
    EXPECT_NE(r.info.notes.find("120.000 fps"), std::string::npos) << r.info.notes;
    EXPECT_TRUE(r.errors.empty());
    ASSERT_EQ(static_cast<long long>(r.body.size()), expected_frames[i - 1]);
    for (std::size_t k = 1; k < r.body.size(); ++k) {
      ASSERT_GT(r.body[k].t, r.body[k - 1].t);
      EXPECT_NEAR(ns_to_s(r.body[k].t - r.body[k - 1].t), 1.0 / 120, 1e-6);
    }
    const BodyPose& j0 = r.body[0].joints;
    EXPECT_NEAR(j0[0].y(), 0.95, 0.03);                    // Hips ≈ 16.9 units · 0.056444
    EXPECT_GT(feet_forward(j0).z(), std::cos(45 / kRad));  // faces +Z
    EXPECT_GT(j0[1].x(), j0[2].x());
    EXPECT_GT(j0[16].x(), j0[17].x());
    EXPECT_GT(j0[13].x(), j0[14].x());
    // spine1/spine3 heights above the pelvis per the table (+0.11 m, +0.22 m).
    EXPECT_NEAR(j0[3].y() - j0[0].y(), 0.11, 0.02);
    EXPECT_NEAR(j0[9].y() - j0[0].y(), 0.22, 0.03);
    double floor = 1e9;
    for (const auto& s : r.body) floor = std::min(floor, min_foot_y(s.joints));
    EXPECT_GT(floor, -0.02);
    EXPECT_LT(floor, 0.08);
    int best = -1;
    for (std::size_t k = 1; k < r.body.size(); ++k)
      if (bvh::is_upright(r.body[k].joints, 15) && pelvis_speed(r.body[k - 1], r.body[k]) < 0.1 &&
          (best < 0 || r.body[k].joints[15].y() > r.body[best].joints[15].y()))
        best = static_cast<int>(k);
    ASSERT_GE(best, 0);
    const BodyPose& j = r.body[best].joints;
    EXPECT_GT(j[15].y() - min_foot_y(j), 1.25);
    EXPECT_LT(j[15].y() - min_foot_y(j), 1.8);
    // CMU foot joints sit 6-9 cm up when the foot is flat (and dip to ~2 cm at push-off), so
    // "on the floor" is looser here than for Bandai.
    EXPECT_LT(min_foot_y(j) - floor, 0.08);
  }
}

// Fractions of upright frames whose gaze proxy is within 30° of horizontal, and whose horizontal
// direction is within 30° of the body forward.
struct GazeStats {
  long n = 0, level = 0, aligned = 0;
  void add(const Read& r) {
    ASSERT_EQ(r.pose.size(), r.body.size());
    for (std::size_t i = 0; i < r.body.size(); ++i) {
      const BodyPose& j = r.body[i].joints;
      if (!bvh::is_upright(j)) continue;
      const Pose& cam = r.pose[i].world_T_device;
      ASSERT_LT((cam.t - j[15]).norm(), 1e-9);  // origin at the head joint
      Vec3 z = cam.q * Vec3::UnitZ(), x = cam.q * Vec3::UnitX(), y = cam.q * Vec3::UnitY();
      ASSERT_LT((x - y.cross(z)).norm(), 1e-9);
      ++n;
      level += std::abs(std::asin(std::clamp(z.y(), -1.0, 1.0))) * kRad < 30;
      Vec3 zh(z.x(), 0, z.z());
      aligned += zh.normalized().dot(bvh::body_forward(j)) > std::cos(30 / kRad);
    }
  }
  double f_level() const { return static_cast<double>(level) / n; }
  double f_aligned() const { return static_cast<double>(aligned) / n; }
};

TEST(BvhRealData, GazeProxyIsLevelAndFacesForward) {
  if (!has_data()) GTEST_SKIP() << "no data at " << data_dir();
  GazeStats bandai;
  for (auto& rec : open(bandai_dir())) bandai.add(read(rec));
  std::printf("bandai gaze proxy: %ld upright frames, %.3f level, %.3f aligned\n", bandai.n, bandai.f_level(),
              bandai.f_aligned());
  EXPECT_GT(bandai.n, 10000);
  EXPECT_GT(bandai.f_level(), 0.9);
  EXPECT_GT(bandai.f_aligned(), 0.9);
  GazeStats cmu;
  for (int i = 1; i <= 3; ++i) {
    GazeStats one;
    auto r = read_file(cmu_file(i));
    one.add(r);
    cmu.add(r);
    std::printf("cmu 131_0%d gaze proxy: %ld upright frames, %.3f level, %.3f aligned\n", i, one.n,
                one.f_level(), one.f_aligned());
    EXPECT_GT(one.f_aligned(), 0.9);
    // 131_02's head pitch is bimodal (about +40° standing, −25° walking around the calibrated
    // mean), so only 131_01 and 131_03 are held to the per-file level check.
    if (i != 2) {
      EXPECT_GT(one.f_level(), 0.9);
    }
  }
  EXPECT_GT(cmu.f_level(), 0.75);
}

}  // namespace bvh_reader_test
}  // namespace pr
