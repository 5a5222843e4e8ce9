#include "nodes/readers/aria_csv.hpp"

#include <cmath>
#include <fmt/format.h>
#include <limits>

#include "nodes/algo/aria.hpp"

namespace pr {

Quat read_quat(const CsvRow& csv, int w, int x, int y, int z) {
  Quat q(csv.real(w), csv.real(x), csv.real(y), csv.real(z));
  double n = q.norm();
  if (n < 0.9 || n > 1.1) throw DataError(csv.where(), fmt::format("quaternion norm {:.4f} is not 1", n));
  q.coeffs() /= n;
  return q;
}

// A timestamp beyond ±292 years of ns is damage, not time (the product overflowed: fuzz/mps_fuzz).
TimeNs us_to_ns(const CsvRow& c, int col) {
  const std::int64_t us = c.integer(col);
  constexpr std::int64_t kMaxUs = std::numeric_limits<std::int64_t>::max() / 1000;
  if (us > kMaxUs || us < -kMaxUs) throw DataError(c.where(), fmt::format("timestamp {} µs is out of range", us));
  return static_cast<TimeNs>(us) * 1000;
}

namespace {

Vec3 read_vec3(const CsvRow& csv, int x, int y, int z) { return {csv.real(x), csv.real(y), csv.real(z)}; }

}  // namespace

std::unique_ptr<Source> open_closed_loop_trajectory(const std::string& path) {
  auto csv = std::make_unique<CsvChunker>(path);
  int ts = csv->require("tracking_timestamp_us");
  int tx = csv->require("tx_world_device"), ty = csv->require("ty_world_device"), tz = csv->require("tz_world_device");
  int qx = csv->require("qx_world_device"), qy = csv->require("qy_world_device"), qz = csv->require("qz_world_device"),
      qw = csv->require("qw_world_device");
  auto parse = [=](const CsvRow& c, PoseSample& s) {
    s.t = us_to_ns(c, ts);
    s.world_T_device.t = read_vec3(c, tx, ty, tz);
    s.world_T_device.q = read_quat(c, qw, qx, qy, qz);
    return true;
  };
  return std::make_unique<CsvSource<PoseBatch>>("trajectory", std::move(csv), parse);
}

std::unique_ptr<Source> open_eye_gaze(const std::string& path, std::string* schema) {
  auto csv = std::make_unique<CsvChunker>(path);
  int ts = csv->require("tracking_timestamp_us");
  int yaw = csv->column("yaw_rads_cpf");
  int lyaw = csv->column("left_yaw_rads_cpf"), ryaw = csv->column("right_yaw_rads_cpf");
  int pitch = csv->require("pitch_rads_cpf");
  int depth = csv->column("depth_m");
  std::string kind;
  if (yaw >= 0) kind = (lyaw >= 0 ? "gen2" : "legacy");
  else if (lyaw >= 0 && ryaw >= 0) kind = "vergence";
  else throw DataError(path + ":1", "eye gaze header has neither yaw_rads_cpf nor left/right_yaw_rads_cpf");
  if (schema) *schema = kind;
  auto parse = [=](const CsvRow& c, GazeSample& s) {
    s.t = us_to_ns(c, ts);
    double y = yaw >= 0 ? c.real(yaw) : aria::combined_yaw(c.real(lyaw), c.real(ryaw));
    double p = c.real(pitch);
    if (std::abs(y) >= M_PI / 2 || std::abs(p) >= M_PI / 2)
      throw DataError(c.where(), fmt::format("gaze angle out of range (yaw {}, pitch {})", y, p));
    s.dir = aria::gaze_dir_from_yaw_pitch(y, p);
    double d = c.real_or(depth, 0.0);  // empty or 0 = unknown
    s.depth_m = d > 0 ? d : std::numeric_limits<double>::quiet_NaN();
    return true;
  };
  return std::make_unique<CsvSource<GazeSampleBatch>>("eye_gaze", std::move(csv), parse);
}

std::unique_ptr<Source> open_wrist_and_palm(const std::string& path) {
  auto csv = std::make_unique<CsvChunker>(path);
  int ts = csv->require("tracking_timestamp_us");
  int lc = csv->require("left_tracking_confidence"), rc = csv->require("right_tracking_confidence");
  auto cols = [&](const char* side, const char* part) {
    return std::array<int, 3>{csv->require(fmt::format("tx_{}_{}_device", side, part)),
                              csv->require(fmt::format("ty_{}_{}_device", side, part)),
                              csv->require(fmt::format("tz_{}_{}_device", side, part))};
  };
  auto lw = cols("left", "wrist"), lp = cols("left", "palm"), rw = cols("right", "wrist"), rp = cols("right", "palm");
  auto parse = [=](const CsvRow& c, HandSample& s) {
    s.t = us_to_ns(c, ts);
    s.in_device_frame = true;
    s.left_wrist = read_vec3(c, lw[0], lw[1], lw[2]);
    s.left_palm = read_vec3(c, lp[0], lp[1], lp[2]);
    s.right_wrist = read_vec3(c, rw[0], rw[1], rw[2]);
    s.right_palm = read_vec3(c, rp[0], rp[1], rp[2]);
    // Confidence −1 = not tracked; the v2 sample also has 0 with a placeholder palm: invalid.
    s.left_valid = c.real(lc) > 0 && !s.left_wrist.isZero();
    s.right_valid = c.real(rc) > 0 && !s.right_wrist.isZero();
    return true;
  };
  return std::make_unique<CsvSource<HandBatch>>("wrist_and_palm", std::move(csv), parse);
}

namespace {

struct ObjectColumns {
  int uid, ts, tx, ty, tz, qw, qx, qy, qz;
  explicit ObjectColumns(const CsvChunker& c)
      : uid(c.require("object_uid")), ts(c.require("timestamp[ns]")), tx(c.require("t_wo_x[m]")),
        ty(c.require("t_wo_y[m]")), tz(c.require("t_wo_z[m]")), qw(c.require("q_wo_w")), qx(c.require("q_wo_x")),
        qy(c.require("q_wo_y")), qz(c.require("q_wo_z")) {}
};

}  // namespace

std::unique_ptr<Source> open_object_poses(const std::string& path, TimeNs offset_ns) {
  auto csv = std::make_unique<CsvChunker>(path);
  ObjectColumns k(*csv);
  auto parse = [=](const CsvRow& c, ObjectState& s) {
    std::int64_t raw = c.integer(k.ts);
    s.uid = c.uinteger(k.uid);
    if (raw != -1 && raw < 0) throw DataError(c.where(), fmt::format("negative timestamp {}", raw));
    s.t = raw == -1 ? 0 : raw + offset_ns;  // static object: one row, valid throughout
    s.world_T_object.t = read_vec3(c, k.tx, k.ty, k.tz);
    s.world_T_object.q = read_quat(c, k.qw, k.qx, k.qy, k.qz);
    return true;
  };
  // Several objects share each timestamp: order is checked per object uid.
  return std::make_unique<CsvSource<ObjectStateBatch>>("objects", std::move(csv), parse, /*strict=*/true,
                                                        [](const ObjectState& s) { return s.uid; });
}

std::unique_ptr<Source> open_object_schema_trajectory(const std::string& path, TimeNs offset_ns) {
  auto csv = std::make_unique<CsvChunker>(path);
  ObjectColumns k(*csv);
  auto parse = [=](const CsvRow& c, PoseSample& s) {
    s.t = c.integer(k.ts) + offset_ns;
    s.world_T_device.t = read_vec3(c, k.tx, k.ty, k.tz);
    s.world_T_device.q = read_quat(c, k.qw, k.qx, k.qy, k.qz);
    return true;
  };
  return std::make_unique<CsvSource<PoseBatch>>("headset_trajectory", std::move(csv), parse);
}

}  // namespace pr
