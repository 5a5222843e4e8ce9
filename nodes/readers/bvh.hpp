#pragma once
// BVH motion capture (input-formats.md §5): header parsing, forward kinematics, mapping to the 22
// HumanML3D/SMPL joints, unit detection and the head-camera gaze proxy. Used by bvh_reader; kept
// free of Sources so the pieces can be tested on their own.
//
// Conventions: rotation channels compose left to right in listed order (R = R1·R2·R3), degrees;
// R_j = R_parent·R_local, p_j = p_parent + R_parent·t_j, where t_j is the joint's OFFSET with any
// position channels replacing the matching components. Worlds stay Y-up and are never mirrored.
#include <Eigen/Core>
#include <array>
#include <cstdint>
#include <istream>
#include <string>
#include <string_view>
#include <vector>

#include "messages/geometry.hpp"

namespace pr::bvh {

using Mat3 = Eigen::Matrix3d;

enum class Channel : std::uint8_t { kXpos, kYpos, kZpos, kXrot, kYrot, kZrot };

struct Joint {
  std::string name;
  int parent = -1;
  Vec3 offset = Vec3::Zero();
  std::vector<Channel> channels;
  int first_value = 0;  // index of this joint's first channel on a motion line
  int line = 0;         // header line that declared the joint
};

struct Skeleton {
  std::vector<Joint> joints;              // file order: parents before children
  int n_values = 0;                       // values per motion line
  int find(std::string_view name) const;  // -1 if absent
};

struct Header {
  std::string path;
  Skeleton skeleton;
  long long frames = 0;            // as declared by "Frames:"
  double frame_time = 0;           // seconds, from "Frame Time:"
  std::size_t motion_line = 0;     // 1-based line number of the first motion line
  std::int64_t motion_offset = 0;  // byte offset of the first motion line
};

/// Parses HIERARCHY .. "Frame Time:" and leaves `in` at the first motion line. Throws DataError
/// naming path:line for syntax errors, unknown channels and bad numbers. Accepts CRLF files.
Header parse_header(std::istream& in, const std::string& path);
Header read_header(const std::string& path);

/// Splits one motion line into exactly `n_values` finite numbers, else DataError at `where`.
void parse_motion_line(std::string_view line, int n_values, std::vector<double>& values,
                       const std::string& where);

/// Global rotation and position of every joint for one frame (positions scaled to metres).
struct Fk {
  std::vector<Mat3> R;
  std::vector<Vec3> p;
};
void forward_kinematics(const Skeleton& s, const double* values, double scale, Fk& out);

enum class Kind { kBandai, kCmu, kSmpl22, kOther };  // kSmpl22: primereach's own export (joints2bvh)
Kind detect_kind(const Skeleton& s);
const char* dataset_name(Kind k);  // "bandai", "cmu", "primereach", "bvh"
/// Metres per BVH unit for a known skeleton: Bandai cm → 0.01, CMU → 0.0254/0.45; 0 if unknown.
double default_scale(Kind k);

/// Each SMPL joint is the mean of two source joints (the same joint twice for a direct match).
struct JointMap {
  Kind kind = Kind::kOther;
  std::array<std::array<int, 2>, kBodyJoints> src{};
  int head = -1;  // source joint whose rotation orients the head camera
};
/// The input-formats.md §5 table for Bandai and CMU; for other skeletons a structural mapping
/// (wrist/ankle/neck/head found by name, the rest by walking the hierarchy). Throws ConfigError
/// naming `path` when the skeleton cannot be mapped.
JointMap map_joints(const Skeleton& s, const std::string& path = {});
/// The structural mapping alone (used for unknown skeletons; tested against the tables).
JointMap map_joints_structural(const Skeleton& s, const std::string& path = {});

BodyPose to_smpl(const JointMap& m, const Fk& fk);

// --- Head camera / gaze proxy -------------------------------------------------------------------

/// Body forward in the ground plane: normalize(l × Y), l = left-minus-right of shoulders plus hips.
/// Zero vector if degenerate.
Vec3 body_forward(const BodyPose& j);
/// Pelvis→neck direction within `max_tilt_deg` of world +Y.
bool is_upright(const BodyPose& j, double max_tilt_deg = 30.0);

/// Head-local forward and up, averaged over upright frames (all frames if none is upright).
struct HeadCalibration {
  Vec3 f_loc = Vec3::UnitZ();
  Vec3 u_loc = Vec3::UnitY();
  int frames = 0;          // frames seen
  int upright_frames = 0;  // frames used (0: fell back to all frames)
};

class HeadCalibrator {
 public:
  void add(const BodyPose& j, const Mat3& R_head);
  HeadCalibration result() const;

 private:
  Vec3 f_up_ = Vec3::Zero(), u_up_ = Vec3::Zero(), f_all_ = Vec3::Zero(), u_all_ = Vec3::Zero();
  int n_ = 0, n_up_ = 0;
};

/// CPF-like camera at the head joint: columns x = y × z (left), y (up), z = R_head·f_loc (forward).
Pose head_camera(const Mat3& R_head, const Vec3& p_head, const HeadCalibration& c);

// --- Whole-file decoding --------------------------------------------------------------------------

struct Frame {
  TimeNs t = 0;
  BodyPose joints;
  Pose camera;  // world_T_head-camera
};

/// A bad motion line or a truncated file, reported in-band before frame `before_frame`.
struct Problem {
  std::size_t before_frame = 0;
  TimeNs t = 0;
  std::string where;
  std::string message;
  bool fatal = false;
};

struct Motion {
  std::vector<Frame> frames;
  std::vector<Problem> problems;
  HeadCalibration calib;
};

/// Reads every motion line of `h` (re-opening the file), two passes: FK + calibration, then the
/// head camera per frame. Frame k (k-th motion line) is at round(k·frame_time·1e9) ns. Bad lines
/// are skipped and reported; never throws for data errors.
Motion read_motion(const Header& h, const JointMap& m, double scale);

}  // namespace pr::bvh
