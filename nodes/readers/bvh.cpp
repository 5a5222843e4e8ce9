#include "nodes/readers/bvh.hpp"

#include "nodes/motion/motion.hpp"

#include <fmt/format.h>

#include <Eigen/Geometry>
#include <algorithm>
#include <cctype>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <set>

#include "nodes/io/csv.hpp"
#include "nodes/node.hpp"

namespace pr::bvh {
namespace {

constexpr double kDeg = M_PI / 180.0;

bool is_space(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\n' || c == '\f' || c == '\v'; }

void strip_cr(std::string& s) {
  if (!s.empty() && s.back() == '\r') s.pop_back();
}

// Whitespace tokens with the line each came from. BVH is token based ("ROOT Hips" and "{" may be
// on one line or two), but errors must still name a line.
class Tokens {
 public:
  Tokens(std::istream& in, const std::string& path) : in_(in), path_(path) {}

  bool next(std::string& tok) {
    while (pos_ >= toks_.size())
      if (!read_line()) return false;
    tok = toks_[pos_++];
    return true;
  }
  std::string expect(std::string_view what) {
    std::string t;
    if (!next(t)) fail(fmt::format("unexpected end of file, expected {}", what));
    return t;
  }
  void expect_word(std::string_view w) {
    std::string t = expect(fmt::format("'{}'", w));
    if (t != w) fail(fmt::format("expected '{}', found '{}'", w, t));
  }
  double number(std::string_view what) {
    std::string t = expect(what);
    double v = 0;
    if (!parse_double(t, v)) fail(fmt::format("{}: not a finite number '{}'", what, t));
    return v;
  }
  long long integer(std::string_view what) {
    std::string t = expect(what);
    std::int64_t v = 0;
    if (!parse_int64(t, v)) fail(fmt::format("{}: not an integer '{}'", what, t));
    return v;
  }
  // Tokens left on the current line (consumed).
  std::vector<std::string> rest_of_line() {
    std::vector<std::string> out(toks_.begin() + static_cast<std::ptrdiff_t>(pos_), toks_.end());
    pos_ = toks_.size();
    return out;
  }
  void push_back_one() { --pos_; }  // un-reads the last token of the current line
  bool line_done() const { return pos_ >= toks_.size(); }
  std::size_t line() const { return line_; }
  std::string where() const { return fmt::format("{}:{}", path_, line_); }
  [[noreturn]] void fail(const std::string& msg) const { throw DataError(where(), msg); }

 private:
  bool read_line() {
    std::string s;
    if (!std::getline(in_, s)) return false;
    ++line_;
    toks_.clear();
    pos_ = 0;
    std::size_t i = 0;
    while (i < s.size()) {
      while (i < s.size() && is_space(s[i])) ++i;
      std::size_t b = i;
      while (i < s.size() && !is_space(s[i])) ++i;
      if (i > b) toks_.push_back(s.substr(b, i - b));
    }
    return true;
  }

  std::istream& in_;
  const std::string& path_;
  std::vector<std::string> toks_;
  std::size_t pos_ = 0;
  std::size_t line_ = 0;
};

bool channel_from(std::string_view s, Channel& c) {
  std::string l(s);
  for (auto& ch : l) ch = static_cast<char>(std::tolower(static_cast<unsigned char>(ch)));
  static const std::pair<const char*, Channel> kNames[] = {
      {"xposition", Channel::kXpos}, {"yposition", Channel::kYpos}, {"zposition", Channel::kZpos},
      {"xrotation", Channel::kXrot}, {"yrotation", Channel::kYrot}, {"zrotation", Channel::kZrot}};
  for (const auto& [n, v] : kNames)
    if (l == n) {
      c = v;
      return true;
    }
  return false;
}

void parse_joint(Tokens& tk, Skeleton& s, int parent) {
  if (tk.line_done()) tk.fail("joint name missing");
  auto words = tk.rest_of_line();
  bool brace = words.back() == "{";
  if (brace) words.pop_back();
  if (words.empty()) tk.fail("joint name missing");
  Joint j;
  for (const auto& w : words) j.name += (j.name.empty() ? "" : " ") + w;
  j.parent = parent;
  j.line = static_cast<int>(tk.line());
  if (!brace) tk.expect_word("{");
  tk.expect_word("OFFSET");
  for (int a = 0; a < 3; ++a) j.offset[a] = tk.number("OFFSET value");
  int self = static_cast<int>(s.joints.size());
  s.joints.push_back(std::move(j));
  bool have_channels = false, have_children = false;
  for (;;) {
    std::string t = tk.expect("CHANNELS, JOINT, End Site or '}'");
    if (t == "CHANNELS") {
      if (have_channels) tk.fail(fmt::format("joint '{}': second CHANNELS line", s.joints[self].name));
      if (have_children)
        tk.fail(fmt::format("joint '{}': CHANNELS after a child joint", s.joints[self].name));
      long long n = tk.integer("channel count");
      if (n < 0 || n > 6)
        tk.fail(fmt::format("joint '{}': channel count {} (expected 0..6)", s.joints[self].name, n));
      std::set<Channel> seen;
      auto& jj = s.joints[self];
      jj.first_value = s.n_values;
      for (long long i = 0; i < n; ++i) {
        std::string c = tk.expect("channel name");
        Channel ch;
        if (!channel_from(c, ch)) tk.fail(fmt::format("joint '{}': unknown channel '{}'", jj.name, c));
        if (!seen.insert(ch).second)
          tk.fail(fmt::format("joint '{}': channel '{}' listed twice", jj.name, c));
        jj.channels.push_back(ch);
      }
      s.n_values += static_cast<int>(n);
      have_channels = true;
    } else if (t == "JOINT") {
      have_children = true;
      parse_joint(tk, s, self);
    } else if (t == "End") {
      tk.expect_word("Site");
      tk.expect_word("{");
      tk.expect_word("OFFSET");
      for (int a = 0; a < 3; ++a) tk.number("End Site OFFSET value");
      tk.expect_word("}");
    } else if (t == "}") {
      return;
    } else {
      tk.fail(fmt::format("joint '{}': unexpected '{}'", s.joints[self].name, t));
    }
  }
}

std::string norm_name(std::string_view raw) {
  auto colon = raw.rfind(':');  // "mixamorig:LeftHand"
  if (colon != std::string_view::npos) raw.remove_prefix(colon + 1);
  std::string out;
  for (char c : raw)
    if (std::isalnum(static_cast<unsigned char>(c)))
      out += static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

}  // namespace

int Skeleton::find(std::string_view name) const {
  for (std::size_t i = 0; i < joints.size(); ++i)
    if (joints[i].name == name) return static_cast<int>(i);
  return -1;
}

Header parse_header(std::istream& in, const std::string& path) {
  Header h;
  h.path = path;
  Tokens tk(in, path);
  tk.expect_word("HIERARCHY");
  std::string t = tk.expect("ROOT");
  if (t != "ROOT") tk.fail(fmt::format("expected 'ROOT', found '{}'", t));
  while (t == "ROOT") {
    parse_joint(tk, h.skeleton, -1);
    t = tk.expect("MOTION");
  }
  if (t != "MOTION") tk.fail(fmt::format("expected 'MOTION' or 'ROOT', found '{}'", t));
  if (!tk.line_done()) tk.fail("unexpected text after MOTION");
  tk.expect_word("Frames:");
  h.frames = tk.integer("frame count");
  if (h.frames < 0) tk.fail(fmt::format("negative frame count {}", h.frames));
  tk.expect_word("Frame");
  tk.expect_word("Time:");
  h.frame_time = tk.number("Frame Time");
  if (h.frame_time <= 0) tk.fail(fmt::format("Frame Time {} is not positive", h.frame_time));
  if (!tk.line_done()) tk.fail("unexpected text after Frame Time");
  h.motion_line = tk.line() + 1;
  auto pos = in.tellg();
  h.motion_offset = pos < 0 ? -1 : static_cast<std::int64_t>(pos);
  return h;
}

Header read_header(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw DataError(path, "cannot open file");
  return parse_header(in, path);
}

void parse_motion_line(std::string_view line, int n_values, std::vector<double>& values,
                       const std::string& where) {
  values.clear();
  std::size_t i = 0;
  int count = 0;
  while (i < line.size()) {
    while (i < line.size() && is_space(line[i])) ++i;
    std::size_t b = i;
    while (i < line.size() && !is_space(line[i])) ++i;
    if (i == b) break;
    std::string_view tok = line.substr(b, i - b);
    ++count;
    if (count > n_values) continue;  // counted for the message below
    double v = 0;
    if (!parse_double(tok, v)) {
      std::string l(tok);
      for (auto& c : l) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
      bool nonfinite = l.find("nan") != std::string::npos || l.find("inf") != std::string::npos;
      throw DataError(where, fmt::format("motion value {} is {} '{}'", count,
                                         nonfinite ? "not finite" : "not a number", tok));
    }
    values.push_back(v);
  }
  if (count != n_values)
    throw DataError(where, fmt::format("motion line has {} values, expected {}", count, n_values));
}

void forward_kinematics(const Skeleton& s, const double* values, double scale, Fk& out) {
  const std::size_t n = s.joints.size();
  out.R.resize(n);
  out.p.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const Joint& j = s.joints[i];
    Vec3 t = j.offset;
    Mat3 R = Mat3::Identity();
    for (std::size_t c = 0; c < j.channels.size(); ++c) {
      double v = values[j.first_value + static_cast<int>(c)];
      switch (j.channels[c]) {
        case Channel::kXpos: t.x() = v; break;  // position channels replace the offset
        case Channel::kYpos: t.y() = v; break;
        case Channel::kZpos: t.z() = v; break;
        case Channel::kXrot: R = R * Eigen::AngleAxisd(v * kDeg, Vec3::UnitX()).toRotationMatrix(); break;
        case Channel::kYrot: R = R * Eigen::AngleAxisd(v * kDeg, Vec3::UnitY()).toRotationMatrix(); break;
        case Channel::kZrot: R = R * Eigen::AngleAxisd(v * kDeg, Vec3::UnitZ()).toRotationMatrix(); break;
      }
    }
    t *= scale;
    if (j.parent < 0) {
      out.R[i] = R;
      out.p[i] = t;
    } else {
      const Mat3& Rp = out.R[j.parent];
      out.R[i] = Rp * R;
      out.p[i] = out.p[j.parent] + Rp * t;
    }
  }
}

// --- Skeleton kinds and joint maps --------------------------------------------------------------

namespace {

// SMPL order (skeleton-and-features.md §1); "a|b" = mid-point of a and b.
// clang-format off
constexpr std::array<const char*, kBodyJoints> kBandai = {
    "Hips",                                         // 0 pelvis
    "UpperLeg_L", "UpperLeg_R", "Spine",            // 1-3 hips, spine1
    "LowerLeg_L", "LowerLeg_R", "Spine|Chest",      // 4-6 knees, spine2
    "Foot_L", "Foot_R", "Chest",                    // 7-9 ankles, spine3
    "Toes_L", "Toes_R", "Neck",                     // 10-12 feet, neck
    "Shoulder_L", "Shoulder_R", "Head",             // 13-15 collars, head
    "UpperArm_L", "UpperArm_R",                     // 16-17 shoulders
    "LowerArm_L", "LowerArm_R",                     // 18-19 elbows
    "Hand_L", "Hand_R"};                            // 20-21 wrists
constexpr std::array<const char*, kBodyJoints> kCmu = {
    "Hips",
    "LeftHip", "RightHip", "Chest",
    "LeftKnee", "RightKnee", "Chest|Chest2",
    "LeftAnkle", "RightAnkle", "Chest2",
    "LeftToe", "RightToe", "Neck",
    "Chest2|LeftShoulder", "Chest2|RightShoulder", "Head",  // CMU collars have zero length
    "LeftShoulder", "RightShoulder",
    "LeftElbow", "RightElbow",
    "LeftWrist", "RightWrist"};
// clang-format on
// Joints whose presence identifies the set (beyond the table).
constexpr const char* kBandaiExtra[] = {"joint_Root"};
constexpr const char* kCmuExtra[] = {"LHipJoint", "RHipJoint",  "lowerback",
                                     "lowerneck", "LeftCollar", "RightCollar"};

bool has_all(const Skeleton& s, const std::array<const char*, kBodyJoints>& table, auto& extra) {
  for (const char* e : extra)
    if (s.find(e) < 0) return false;
  for (const char* entry : table) {
    std::string_view v(entry);
    auto bar = v.find('|');
    if (s.find(v.substr(0, bar)) < 0) return false;
    if (bar != std::string_view::npos && s.find(v.substr(bar + 1)) < 0) return false;
  }
  return true;
}

JointMap map_table(const Skeleton& s, Kind kind, const std::array<const char*, kBodyJoints>& table) {
  JointMap m;
  m.kind = kind;
  for (int i = 0; i < kBodyJoints; ++i) {
    std::string_view v(table[i]);
    auto bar = v.find('|');
    int a = s.find(v.substr(0, bar));
    int b = bar == std::string_view::npos ? a : s.find(v.substr(bar + 1));
    m.src[i] = {a, b};
  }
  m.head = s.find("Head");
  return m;
}

bool zero_offset(const Joint& j) { return j.offset.norm() < 1e-9; }

// Nearest ancestor at a distinct position (skips joints that coincide with their own parent).
int eff_parent(const Skeleton& s, int j) {
  int a = s.joints[j].parent;
  while (a >= 0 && zero_offset(s.joints[a]) && s.joints[a].parent >= 0) a = s.joints[a].parent;
  return a;
}

int find_alias(const Skeleton& s, std::initializer_list<const char*> aliases) {
  for (const char* a : aliases)
    for (std::size_t i = 0; i < s.joints.size(); ++i)
      if (norm_name(s.joints[i].name) == a) return static_cast<int>(i);
  return -1;
}

bool is_ancestor(const Skeleton& s, int a, int j) {
  for (int p = s.joints[j].parent; p >= 0; p = s.joints[p].parent)
    if (p == a) return true;
  return false;
}

}  // namespace

Kind detect_kind(const Skeleton& s) {
  bool smpl = true;
  for (const char* n : motion::kJointNames) smpl = smpl && s.find(n) >= 0;
  if (smpl) return Kind::kSmpl22;
  if (has_all(s, kBandai, kBandaiExtra)) return Kind::kBandai;
  if (has_all(s, kCmu, kCmuExtra)) return Kind::kCmu;
  return Kind::kOther;
}

const char* dataset_name(Kind k) {
  switch (k) {
    case Kind::kBandai: return "bandai";
    case Kind::kCmu: return "cmu";
    case Kind::kSmpl22: return "primereach";
    case Kind::kOther: break;
  }
  return "bvh";
}

double default_scale(Kind k) {
  switch (k) {
    case Kind::kBandai: return 0.01;        // centimetres
    case Kind::kCmu: return 0.0254 / 0.45;  // CMU ASF length unit (inches / 0.45)
    case Kind::kSmpl22: return 1.0;         // written in metres
    case Kind::kOther: break;
  }
  return 0.0;
}

JointMap map_joints_structural(const Skeleton& s, const std::string& path) {
  auto fail = [&](const std::string& what) -> ConfigError {
    return ConfigError(fmt::format("{}: cannot map the BVH skeleton to the 22 SMPL joints: {}", path, what));
  };
  if (s.joints.empty()) throw fail("no joints");
  JointMap m;
  m.kind = Kind::kOther;
  int pelvis = find_alias(s, {"hips", "pelvis", "hip", "root"});
  if (pelvis < 0) pelvis = 0;
  int neck = find_alias(s, {"neck", "neck1", "upperneck", "lowerneck"});
  int head = find_alias(s, {"head"});
  if (neck < 0) throw fail("no Neck joint");
  if (head < 0) throw fail("no Head joint");
  m.head = head;
  auto pair = [&](int i, int a, int b = -1) { m.src[i] = {a, b < 0 ? a : b}; };
  pair(0, pelvis);
  pair(12, neck);
  pair(15, head);

  int spine3 = -1;
  // Arms: wrist by name, the rest by walking up the hierarchy.
  for (int side = 0; side < 2; ++side) {
    bool left = side == 0;
    int wrist = left ? find_alias(s, {"leftwrist", "wristl", "lwrist", "lefthand", "handl", "lhand"})
                     : find_alias(s, {"rightwrist", "wristr", "rwrist", "righthand", "handr", "rhand"});
    if (wrist < 0) throw fail(fmt::format("no {} wrist/hand joint", left ? "left" : "right"));
    int elbow = eff_parent(s, wrist);
    int shoulder = elbow >= 0 ? eff_parent(s, elbow) : -1;
    int above = shoulder >= 0 ? eff_parent(s, shoulder) : -1;
    if (above < 0) throw fail(fmt::format("{} arm chain too short", left ? "left" : "right"));
    int collar_a = above, collar_b = above, branch = -1;
    if (above == neck || is_ancestor(s, above, neck)) {
      collar_b = shoulder;  // no separate collar bone: mid-point of spine and shoulder (as CMU)
      branch = above;
    } else {
      branch = eff_parent(s, above);
      if (branch < 0 || !(branch == neck || is_ancestor(s, branch, neck)))
        throw fail(fmt::format("{} collar does not branch from the spine", left ? "left" : "right"));
    }
    if (left) spine3 = branch;
    pair(left ? 20 : 21, wrist);
    pair(left ? 18 : 19, elbow);
    pair(left ? 16 : 17, shoulder);
    pair(left ? 13 : 14, collar_a, collar_b);
  }
  if (spine3 == neck) throw fail("collars branch at the neck");
  pair(9, spine3);
  // Spine joints between the pelvis and spine3, bottom up, ignoring ones that coincide with a parent.
  std::vector<int> chain;
  for (int p = s.joints[spine3].parent; p >= 0 && p != pelvis; p = s.joints[p].parent)
    if (!zero_offset(s.joints[p])) chain.insert(chain.begin(), p);
  if (chain.empty()) {
    pair(3, pelvis, spine3);
    pair(6, spine3);
  } else if (chain.size() == 1) {
    pair(3, chain[0]);
    pair(6, chain[0], spine3);
  } else {
    pair(3, chain[0]);
    pair(6, chain[std::max<std::size_t>(1, chain.size() / 2)]);
  }
  // Legs: ankle by name, knee and hip above it, toe below it.
  for (int side = 0; side < 2; ++side) {
    bool left = side == 0;
    int ankle = left ? find_alias(s, {"leftankle", "anklel", "lankle", "leftfoot", "footl", "lfoot"})
                     : find_alias(s, {"rightankle", "ankler", "rankle", "rightfoot", "footr", "rfoot"});
    if (ankle < 0) throw fail(fmt::format("no {} ankle/foot joint", left ? "left" : "right"));
    int knee = eff_parent(s, ankle);
    int hip = knee >= 0 ? eff_parent(s, knee) : -1;
    if (hip < 0) throw fail(fmt::format("{} leg chain too short", left ? "left" : "right"));
    int toe = ankle;
    for (int cur = ankle;;) {
      int child = -1;
      for (std::size_t i = 0; i < s.joints.size(); ++i)
        if (s.joints[i].parent == cur) {
          child = static_cast<int>(i);
          break;
        }
      if (child < 0) break;
      if (!zero_offset(s.joints[child])) {
        toe = child;
        break;
      }
      cur = child;
    }
    pair(left ? 7 : 8, ankle);
    pair(left ? 4 : 5, knee);
    pair(left ? 1 : 2, hip);
    pair(left ? 10 : 11, toe);
  }
  return m;
}

JointMap map_joints(const Skeleton& s, const std::string& path) {
  switch (detect_kind(s)) {
    case Kind::kBandai: return map_table(s, Kind::kBandai, kBandai);
    case Kind::kCmu: return map_table(s, Kind::kCmu, kCmu);
    case Kind::kSmpl22: {
      JointMap m;
      m.kind = Kind::kSmpl22;
      for (int i = 0; i < kBodyJoints; ++i) m.src[i] = {s.find(motion::kJointNames[i]), s.find(motion::kJointNames[i])};
      m.head = s.find("head");
      return m;
    }
    case Kind::kOther: break;
  }
  return map_joints_structural(s, path);
}

BodyPose to_smpl(const JointMap& m, const Fk& fk) {
  BodyPose out;
  for (int i = 0; i < kBodyJoints; ++i) {
    auto [a, b] = m.src[i];
    out[i] = a == b ? fk.p[a] : Vec3(0.5 * (fk.p[a] + fk.p[b]));
  }
  return out;
}

// --- Head camera ----------------------------------------------------------------------------------

Vec3 body_forward(const BodyPose& j) {
  // Shoulders and hips together: steadier than either alone while an arm reaches.
  Vec3 left = (j[16] - j[17]) + (j[1] - j[2]);
  Vec3 f = left.cross(Vec3::UnitY());
  double n = f.norm();
  return n < 1e-9 ? Vec3::Zero() : Vec3(f / n);
}

bool is_upright(const BodyPose& j, double max_tilt_deg) {
  Vec3 up = j[12] - j[0];
  double n = up.norm();
  if (n < 1e-9) return false;
  return up.y() / n >= std::cos(max_tilt_deg * kDeg);
}

void HeadCalibrator::add(const BodyPose& j, const Mat3& R_head) {
  Vec3 f = body_forward(j);
  if (f.isZero()) return;
  Vec3 fl = R_head.transpose() * f, ul = R_head.transpose() * Vec3::UnitY();
  ++n_;
  f_all_ += fl;
  u_all_ += ul;
  if (is_upright(j)) {
    ++n_up_;
    f_up_ += fl;
    u_up_ += ul;
  }
}

HeadCalibration HeadCalibrator::result() const {
  HeadCalibration c;
  c.frames = n_;
  c.upright_frames = n_up_;
  Vec3 f = n_up_ > 0 ? f_up_ : f_all_, u = n_up_ > 0 ? u_up_ : u_all_;
  if (f.norm() > 1e-9) c.f_loc = f.normalized();
  u -= u.dot(c.f_loc) * c.f_loc;
  if (u.norm() > 1e-9)
    c.u_loc = u.normalized();
  else
    c.u_loc = c.f_loc.unitOrthogonal();
  return c;
}

Pose head_camera(const Mat3& R_head, const Vec3& p_head, const HeadCalibration& c) {
  Vec3 z = (R_head * c.f_loc).normalized();
  Vec3 y = R_head * c.u_loc;
  y -= y.dot(z) * z;
  y = y.norm() > 1e-9 ? Vec3(y.normalized()) : z.unitOrthogonal();
  Vec3 x = y.cross(z);
  Mat3 M;
  M.col(0) = x;
  M.col(1) = y;
  M.col(2) = z;
  return Pose{p_head, Quat(M).normalized()};
}

// --- Whole file -------------------------------------------------------------------------------------

Motion read_motion(const Header& h, const JointMap& m, double scale) {
  Motion out;
  std::ifstream in(h.path, std::ios::binary);
  if (!in) {
    out.problems.push_back(
        {0, 0, h.path, fmt::format("{}: cannot reopen file for its motion data", h.path), true});
    return out;
  }
  const bool header_ends_file = h.motion_offset < 0;  // "Frame Time:" was the last line
  if (!header_ends_file) in.seekg(h.motion_offset);
  const int n_values = h.skeleton.n_values;
  std::vector<double> values;
  std::vector<Mat3> R_head;
  Fk fk;
  HeadCalibrator calib;
  std::size_t line_no = h.motion_line - 1;
  long long k = 0;
  int bad = 0;
  bool stopped = false;
  TimeNs last_t = 0;
  // Room for the declared frames, but never more than the file's bytes can hold (a motion line
  // has n_values numbers of at least two bytes each): a 6 KB file declaring a million frames
  // reserved 608 MB (found by fuzzing: under ASan, 12 s per such input).
  std::error_code size_error;
  const auto file_bytes = std::filesystem::file_size(h.path, size_error);
  const long long room = size_error ? 0 : static_cast<long long>(file_bytes) / (2LL * std::max(n_values, 1)) + 1;
  out.frames.reserve(static_cast<std::size_t>(std::min({h.frames, room, 1'000'000LL})));
  std::string line;
  while (!header_ends_file && std::getline(in, line)) {
    ++line_no;
    strip_cr(line);
    if (std::all_of(line.begin(), line.end(), is_space)) continue;  // blank lines carry no frame
    std::string where = fmt::format("{}:{}", h.path, line_no);
    if (k >= h.frames) {
      out.problems.push_back(
          {out.frames.size(), last_t, where,
           fmt::format("{}: more motion lines than the {} frames declared; rest ignored", where, h.frames)});
      stopped = true;
      break;
    }
    TimeNs t = static_cast<TimeNs>(std::llround(static_cast<double>(k) * h.frame_time * 1e9));
    ++k;
    try {
      parse_motion_line(line, n_values, values, where);
    } catch (const DataError& e) {
      out.problems.push_back({out.frames.size(), last_t, e.where(), e.what()});
      if (++bad > 1000) {  // a file this broken is not worth reading on
        out.problems.push_back(
            {out.frames.size(), last_t, where, "too many bad motion lines, rest of file skipped"});
        stopped = true;
        break;
      }
      continue;
    }
    forward_kinematics(h.skeleton, values.data(), scale, fk);
    Frame f;
    f.t = t;
    f.joints = to_smpl(m, fk);
    R_head.push_back(fk.R[m.head]);
    calib.add(f.joints, R_head.back());
    out.frames.push_back(f);
    last_t = t;
  }
  if (!stopped && k < h.frames) {
    std::string where = fmt::format("{}:{}", h.path, line_no + 1);
    out.problems.push_back({out.frames.size(), last_t, where,
                            fmt::format("{}: truncated: {} of {} declared frames", where, k, h.frames)});
  }
  // Second pass: the camera needs the calibration from every frame.
  out.calib = calib.result();
  for (std::size_t i = 0; i < out.frames.size(); ++i)
    out.frames[i].camera = head_camera(R_head[i], out.frames[i].joints[15], out.calib);
  return out;
}

}  // namespace pr::bvh
