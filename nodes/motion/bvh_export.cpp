#include "nodes/motion/bvh_export.hpp"

#include <Eigen/SVD>
#include <cmath>
#include <fmt/format.h>
#include <stdexcept>

#include "nodes/io/atomic_file.hpp"

namespace pr::motion {
namespace {

using Mat3 = Eigen::Matrix3d;

std::array<std::vector<int>, kJoints> children_of() {
  std::array<std::vector<int>, kJoints> c;
  for (int j = 1; j < kJoints; ++j) c[kParents[j]].push_back(j);
  return c;
}

Mat3 swing(const Vec3& from, const Vec3& to) { return qmatrix(qbetween(from, to)); }

// Rotation R minimising Σ |R·a_i − b_i|² (Kabsch, proper).
Mat3 kabsch(const std::vector<Vec3>& a, const std::vector<Vec3>& b) {
  Mat3 h = Mat3::Zero();
  for (std::size_t i = 0; i < a.size(); ++i) h += a[i] * b[i].transpose();
  Eigen::JacobiSVD<Mat3> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Mat3 d = Mat3::Identity();
  d(2, 2) = (svd.matrixV() * svd.matrixU().transpose()).determinant() < 0 ? -1 : 1;
  return svd.matrixV() * d * svd.matrixU().transpose();
}

// The children of branching joints (pelvis, spine3) carry position channels: HumanML3D turns every
// bone on its own, so one rotation at the branch cannot place all of them.
bool has_position(int j, const std::array<std::vector<int>, kJoints>& kids) {
  return j == 0 || kids[kParents[j]].size() > 1;
}

// Writes joint j's block; `order` receives the joints in declaration order (the motion lines'
// channel order).
void hierarchy(std::string& out, int j, int depth, const std::array<std::vector<int>, kJoints>& kids,
               const std::array<Vec3, kJoints>& offsets, std::vector<int>& order) {
  order.push_back(j);
  const std::string pad(static_cast<std::size_t>(2 * depth), ' ');
  const Vec3& o = offsets[j];
  const char* channels = has_position(j, kids) ? "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
                                               : "CHANNELS 3 Zrotation Xrotation Yrotation";
  if (j == 0) {
    out += fmt::format("ROOT {}\n{{\n  OFFSET 0.000000 0.000000 0.000000\n  {}\n", kJointNames[j], channels);
  } else {
    out += fmt::format("{}JOINT {}\n{}{{\n{}  OFFSET {:.6f} {:.6f} {:.6f}\n{}  {}\n", pad, kJointNames[j], pad, pad, o.x(), o.y(),
                       o.z(), pad, channels);
  }
  if (kids[j].empty()) {
    // End sites give the leaf bones a length for viewers.
    const Vec3 e = (j == 15 ? Vec3(0, 0.1, 0) : kRawOffsets[j] * 0.06);
    out += fmt::format("{}  End Site\n{}  {{\n{}    OFFSET {:.6f} {:.6f} {:.6f}\n{}  }}\n", pad, pad, pad, e.x(), e.y(), e.z(), pad);
  }
  for (int c : kids[j]) hierarchy(out, c, depth + 1, kids, offsets, order);
  out += pad + "}\n";
}

}  // namespace

std::string to_bvh(const Frames& frames, double fps) {
  if (frames.empty()) throw std::invalid_argument("to_bvh: no frames");
  if (!(fps > 0)) throw std::invalid_argument("to_bvh: fps must be positive");
  const auto kids = children_of();
  // Rest offsets: the skeleton's rest directions times each bone's mean length.
  std::array<Vec3, kJoints> offsets{};
  for (int j = 1; j < kJoints; ++j) {
    double len = 0;
    for (const auto& f : frames) len += (f[j] - f[kParents[j]]).norm();
    offsets[j] = kRawOffsets[j] * (len / static_cast<double>(frames.size()));
  }
  std::string out = "HIERARCHY\n";
  std::vector<int> order;
  hierarchy(out, 0, 0, kids, offsets, order);
  out += fmt::format("MOTION\nFrames: {}\nFrame Time: {:.6f}\n", frames.size(), 1.0 / fps);
  std::array<Mat3, kJoints> global;
  for (const auto& f : frames) {
    // Global rotations, parents first (kParents lists parents before children).
    for (int j = 0; j < kJoints; ++j) {
      const Mat3 parent = j == 0 ? Mat3::Identity() : global[kParents[j]];
      if (kids[j].empty()) {
        global[j] = parent;
      } else if (kids[j].size() == 1) {
        const int c = kids[j][0];
        global[j] = swing(parent * offsets[c], f[c] - f[j]) * parent;
      } else {
        std::vector<Vec3> a, b;
        for (int c : kids[j]) {
          a.push_back(offsets[c]);
          b.push_back(f[c] - f[j]);
        }
        global[j] = kabsch(a, b);
      }
    }
    std::string line;
    for (int j : order) {
      if (has_position(j, kids)) {
        const Vec3 t = j == 0 ? f[0] : Vec3(global[kParents[j]].transpose() * (f[j] - f[kParents[j]]));
        line += fmt::format("{}{:.6f} {:.6f} {:.6f}", line.empty() ? "" : " ", t.x(), t.y(), t.z());
      }
      const Mat3 local = j == 0 ? global[0] : Mat3(global[kParents[j]].transpose() * global[j]);
      const Vec3 e = local.eulerAngles(2, 0, 1) * (180.0 / M_PI);  // R = Rz·Rx·Ry, the channel order
      line += fmt::format(" {:.6f} {:.6f} {:.6f}", e[0], e[1], e[2]);
    }
    out += line + "\n";
  }
  return out;
}

void write_bvh(const std::string& path, const Frames& frames, double fps) { write_file_atomic(path, to_bvh(frames, fps)); }

}  // namespace pr::motion
