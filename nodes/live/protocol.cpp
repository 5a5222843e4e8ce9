#include "nodes/live/protocol.hpp"

#include <algorithm>
#include <cmath>
#include <fmt/format.h>
#include <msgpack.hpp>

#include "nodes/algo/aria.hpp"

namespace pr::live {

namespace {

// ---------------------------------------------------------------- reading

/// Strings travel on as JSON (index.json, the live output): they must be UTF-8.
bool valid_utf8(std::string_view s) {
  std::size_t i = 0;
  while (i < s.size()) {
    const auto c = static_cast<unsigned char>(s[i]);
    int n = c < 0x80 ? 0 : (c >> 5) == 0x6 ? 1 : (c >> 4) == 0xe ? 2 : (c >> 3) == 0x1e ? 3 : -1;
    if (n < 0 || i + static_cast<std::size_t>(n) >= s.size()) return false;  // bad lead byte or cut short
    for (int k = 1; k <= n; ++k)
      if ((static_cast<unsigned char>(s[i + k]) >> 6) != 0x2) return false;
    i += static_cast<std::size_t>(n) + 1;
  }
  return true;
}

/// The map of one message, with typed accessors that throw Malformed naming the key.
class Fields {
 public:
  Fields(const msgpack::object& map, std::string stream, long long seq)
      : map_(map), stream_(std::move(stream)), seq_(seq) {}

  void set_id(std::string stream, long long seq) {
    stream_ = std::move(stream);
    seq_ = seq;
  }

  const msgpack::object* find(std::string_view key) const {
    const auto& m = map_.via.map;
    for (std::uint32_t i = 0; i < m.size; ++i) {
      const auto& k = m.ptr[i].key;
      if (k.type == msgpack::type::STR && std::string_view(k.via.str.ptr, k.via.str.size) == key) return &m.ptr[i].val;
    }
    return nullptr;
  }
  const msgpack::object& need(std::string_view key) const {
    const auto* o = find(key);
    if (!o) fail("missing_key", fmt::format("missing key '{}'", key));
    return *o;
  }

  /// A nested map, counted against the same stream and seq.
  Fields nested(const msgpack::object& map) const { return Fields(map, stream_, seq_); }

  [[noreturn]] void fail(const char* kind, const std::string& what) const { throw Malformed(kind, what, stream_, seq_); }

  std::int64_t integer(std::string_view key, const msgpack::object& o) const {
    if (o.type == msgpack::type::POSITIVE_INTEGER) {
      if (o.via.u64 > static_cast<std::uint64_t>(INT64_MAX)) fail("bad_value", fmt::format("'{}' is out of range", key));
      return static_cast<std::int64_t>(o.via.u64);
    }
    if (o.type == msgpack::type::NEGATIVE_INTEGER) return o.via.i64;
    fail("wrong_type", fmt::format("'{}' must be an integer", key));
  }
  std::int64_t integer(std::string_view key) const { return integer(key, need(key)); }

  /// A number (float or int); NaN allowed only when `allow_nan`.
  double number(std::string_view key, const msgpack::object& o, bool allow_nan = false) const {
    double v;
    switch (o.type) {
      case msgpack::type::FLOAT32:
      case msgpack::type::FLOAT64: v = o.via.f64; break;
      case msgpack::type::POSITIVE_INTEGER: v = static_cast<double>(o.via.u64); break;
      case msgpack::type::NEGATIVE_INTEGER: v = static_cast<double>(o.via.i64); break;
      default: fail("wrong_type", fmt::format("'{}' must hold numbers", key));
    }
    if (!std::isfinite(v) && !(allow_nan && std::isnan(v))) fail("not_finite", fmt::format("'{}' holds {}", key, v));
    return v;
  }

  std::string str(std::string_view key, const msgpack::object& o) const {
    if (o.type != msgpack::type::STR) fail("wrong_type", fmt::format("'{}' must be a string", key));
    std::string s(o.via.str.ptr, o.via.str.size);
    if (!valid_utf8(s)) fail("bad_value", fmt::format("'{}' is not valid UTF-8", key));
    return s;
  }
  std::string str(std::string_view key) const { return str(key, need(key)); }

  const msgpack::object_array& array(std::string_view key, const msgpack::object& o) const {
    if (o.type != msgpack::type::ARRAY) fail("wrong_type", fmt::format("'{}' must be an array", key));
    return o.via.array;
  }

  /// A column of numbers with `rows` × `width` entries (NaN allowed per `allow_nan`).
  std::vector<double> numbers(std::string_view key, std::size_t rows, std::size_t width, bool allow_nan = false,
                              const msgpack::object* o = nullptr) const {
    const auto& a = array(key, o ? *o : need(key));
    if (a.size != rows * width)
      fail("unequal_columns", fmt::format("'{}' has {} values, expected {} ({} rows × {})", key, a.size, rows * width,
                                          rows, width));
    std::vector<double> v(a.size);
    for (std::uint32_t i = 0; i < a.size; ++i) v[i] = number(key, a.ptr[i], allow_nan);
    return v;
  }

  /// t_ns: non-decreasing device-clock integers.
  std::vector<TimeNs> times() const {
    const auto& a = array("t_ns", need("t_ns"));
    std::vector<TimeNs> t(a.size);
    for (std::uint32_t i = 0; i < a.size; ++i) {
      t[i] = integer("t_ns", a.ptr[i]);
      if (i > 0 && t[i] < t[i - 1])
        fail("bad_value", fmt::format("t_ns decreases within the message (row {}: {} after {})", i, t[i], t[i - 1]));
    }
    return t;
  }

 private:
  const msgpack::object& map_;
  std::string stream_;
  long long seq_;
};

Vec3 vec3_at(const std::vector<double>& v, std::size_t i) { return {v[3 * i], v[3 * i + 1], v[3 * i + 2]}; }

/// A 4×4 row-major rigid transform; anything else is bad_value.
Pose pose_at(const Fields& f, std::string_view key, const std::vector<double>& v, std::size_t i) {
  const double* m = v.data() + 16 * i;
  Eigen::Matrix3d r;
  r << m[0], m[1], m[2], m[4], m[5], m[6], m[8], m[9], m[10];
  const double orth = (r.transpose() * r - Eigen::Matrix3d::Identity()).cwiseAbs().maxCoeff();
  if (orth > 1e-3 || r.determinant() < 0 || std::abs(m[12]) > 1e-9 || std::abs(m[13]) > 1e-9 ||
      std::abs(m[14]) > 1e-9 || std::abs(m[15] - 1) > 1e-9)
    f.fail("bad_value", fmt::format("'{}' row {} is not a rigid 4×4 transform", key, i));
  Pose p;
  p.t = Vec3(m[3], m[7], m[11]);
  p.q = Quat(r).normalized();
  return p;
}

Hello read_hello(const Fields& f) {
  Hello h;
  h.dataset = f.str("dataset");
  h.device = f.str("device");
  const std::string up = f.str("world_up");
  if (up != "y" && up != "z") f.fail("bad_value", fmt::format("world_up must be \"y\" or \"z\", not \"{}\"", up));
  h.world_up = up[0];
  if (const auto* o = f.find("T_device_cpf")) {
    auto v = f.numbers("T_device_cpf", 1, 16, false, o);
    h.device_T_cpf = pose_at(f, "T_device_cpf", v, 0);
    h.has_device_T_cpf = true;
  }
  if (const auto* o = f.find("has")) {
    const auto& a = f.array("has", *o);
    h.has_list = true;
    for (std::uint32_t i = 0; i < a.size; ++i) h.has.push_back(f.str("has", a.ptr[i]));
  }
  return h;
}

PoseBatch read_pose(const Fields& f) {
  auto t = f.times();
  auto m = f.numbers("T_world_device", t.size(), 16);
  PoseBatch b;
  b.samples.resize(t.size());
  for (std::size_t i = 0; i < t.size(); ++i) b.samples[i] = {t[i], pose_at(f, "T_world_device", m, i)};
  return b;
}

GazeSampleBatch read_gaze(const Fields& f) {
  auto t = f.times();
  auto yaw = f.numbers("yaw_rad", t.size(), 1);
  auto pitch = f.numbers("pitch_rad", t.size(), 1);
  std::vector<double> depth;
  if (const auto* o = f.find("depth_m")) depth = f.numbers("depth_m", t.size(), 1, true, o);
  GazeSampleBatch b;
  b.samples.resize(t.size());
  for (std::size_t i = 0; i < t.size(); ++i) {
    if (std::abs(yaw[i]) >= M_PI / 2 || std::abs(pitch[i]) >= M_PI / 2)
      f.fail("bad_value", fmt::format("gaze row {}: yaw {} / pitch {} rad out of (−π/2, π/2)", i, yaw[i], pitch[i]));
    b.samples[i].t = t[i];
    b.samples[i].dir = aria::gaze_dir_from_yaw_pitch(yaw[i], pitch[i]);
    b.samples[i].depth_m = depth.empty() ? std::nan("") : depth[i];
  }
  return b;
}

HandBatch read_hands(const Fields& f) {
  auto t = f.times();
  const std::size_t n = t.size();
  auto lc = f.numbers("left_conf", n, 1), rc = f.numbers("right_conf", n, 1);
  // An untracked hand (conf 0) may carry NaN positions; a tracked one may not.
  auto lw = f.numbers("left_wrist", n, 3, true), rw = f.numbers("right_wrist", n, 3, true);
  std::vector<double> lp, rp;
  if (const auto* o = f.find("left_palm")) lp = f.numbers("left_palm", n, 3, true, o);
  if (const auto* o = f.find("right_palm")) rp = f.numbers("right_palm", n, 3, true, o);
  HandBatch b;
  b.samples.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    HandSample& s = b.samples[i];
    s.t = t[i];
    s.in_device_frame = true;
    s.left_valid = lc[i] > 0;
    s.right_valid = rc[i] > 0;
    s.left_wrist = vec3_at(lw, i);
    s.right_wrist = vec3_at(rw, i);
    s.left_palm = lp.empty() ? s.left_wrist : vec3_at(lp, i);
    s.right_palm = rp.empty() ? s.right_wrist : vec3_at(rp, i);
    auto finite = [](const Vec3& v) { return v.allFinite(); };
    if ((s.left_valid && !(finite(s.left_wrist) && finite(s.left_palm))) ||
        (s.right_valid && !(finite(s.right_wrist) && finite(s.right_palm))))
      f.fail("not_finite", fmt::format("hands row {}: a tracked hand (conf > 0) has a NaN position", i));
    if (!s.left_valid) s.left_wrist = s.left_palm = Vec3::Zero();
    if (!s.right_valid) s.right_wrist = s.right_palm = Vec3::Zero();
  }
  return b;
}

ObjectInfo read_object_info(const Fields& f) {
  ObjectInfo o;
  const std::int64_t uid = f.integer("uid");
  if (uid < 0) f.fail("bad_value", "uid must not be negative");
  o.uid = static_cast<std::uint64_t>(uid);
  o.name = f.str("name");
  o.is_dynamic = true;
  const auto* lo = f.find("box_min");
  const auto* hi = f.find("box_max");
  if ((lo == nullptr) != (hi == nullptr)) f.fail("missing_key", "box_min and box_max go together");
  if (lo) {
    auto a = f.numbers("box_min", 1, 3, false, lo), b = f.numbers("box_max", 1, 3, false, hi);
    o.has_box = true;
    o.box_min = vec3_at(a, 0);
    o.box_max = vec3_at(b, 0);
    if ((o.box_max.array() < o.box_min.array()).any()) f.fail("bad_value", "box_max is below box_min");
  }
  return o;
}

ObjectStateBatch read_objects(const Fields& f) {
  auto t = f.times();
  const auto& uids = f.array("uid", f.need("uid"));
  if (uids.size != t.size())
    f.fail("unequal_columns", fmt::format("'uid' has {} rows, t_ns {}", uids.size, t.size()));
  auto m = f.numbers("T_world_object", t.size(), 16);
  ObjectStateBatch b;
  b.samples.resize(t.size());
  for (std::size_t i = 0; i < t.size(); ++i) {
    const std::int64_t uid = f.integer("uid", uids.ptr[i]);
    if (uid < 0) f.fail("bad_value", "uid must not be negative");
    b.samples[i] = {t[i], static_cast<std::uint64_t>(uid), pose_at(f, "T_world_object", m, i)};
  }
  return b;
}

BodyBatch read_body(const Fields& f) {
  auto t = f.times();
  auto j = f.numbers("joints", t.size(), kBodyJoints * 3);
  BodyBatch b;
  b.samples.resize(t.size());
  for (std::size_t i = 0; i < t.size(); ++i) {
    b.samples[i].t = t[i];
    for (int k = 0; k < kBodyJoints; ++k) b.samples[i].joints[k] = vec3_at(j, i * kBodyJoints + k);
  }
  return b;
}

Event read_event(const Fields& f, std::uint64_t seq) {
  Event e;
  e.t_event = f.integer("t_ns");
  const std::string action = f.str("action");
  if (action == "pick") e.action = Action::kPick;
  else if (action == "put") e.action = Action::kPut;
  else f.fail("bad_value", fmt::format("action must be \"pick\" or \"put\", not \"{}\"", action));
  e.object = f.str("object");
  const auto& target = f.need("target");
  if (target.type != msgpack::type::MAP) f.fail("wrong_type", "'target' must be a map");
  Fields t = f.nested(target);
  auto c = f.numbers("target.center", 1, 3, false, &t.need("center"));
  const auto* lo = t.find("min");
  const auto* hi = t.find("max");
  if ((lo == nullptr) != (hi == nullptr)) f.fail("missing_key", "target.min and target.max go together");
  if (lo) {
    auto a = f.numbers("target.min", 1, 3, false, lo), b = f.numbers("target.max", 1, 3, false, hi);
    e.target = Target::box(vec3_at(a, 0), vec3_at(b, 0));
    if ((e.target.max.array() < e.target.min.array()).any()) f.fail("bad_value", "target.max is below target.min");
    e.target.center = vec3_at(c, 0);
  } else {
    e.target = Target::point(vec3_at(c, 0));
  }
  if (const auto* o = f.find("window_start_ns")) {
    e.window_start = f.integer("window_start_ns", *o);
    if (e.window_start > e.t_event) f.fail("bad_value", "window_start_ns is after t_ns");
  }
  e.key = f.find("key") ? f.str("key") : fmt::format("seq{}", seq);
  e.source = "live";
  return e;
}

// ---------------------------------------------------------------- writing

using Packer = msgpack::packer<msgpack::sbuffer>;

void key(Packer& pk, std::string_view k) {
  pk.pack_str(static_cast<std::uint32_t>(k.size()));
  pk.pack_str_body(k.data(), static_cast<std::uint32_t>(k.size()));
}
void text(Packer& pk, std::string_view s) { key(pk, s); }
void vec3(Packer& pk, const Vec3& v) {
  pk.pack_array(3);
  for (int i = 0; i < 3; ++i) pk.pack_double(v[i]);
}
void matrix(Packer& pk, const Pose& p) {
  const Eigen::Matrix3d r = p.q.toRotationMatrix();
  for (int i = 0; i < 3; ++i) {
    for (int j = 0; j < 3; ++j) pk.pack_double(r(i, j));
    pk.pack_double(p.t[i]);
  }
  for (double v : {0.0, 0.0, 0.0, 1.0}) pk.pack_double(v);
}
template <class S, class F>
void times(Packer& pk, const std::vector<S>& s, F&& t) {
  key(pk, "t_ns");
  pk.pack_array(static_cast<std::uint32_t>(s.size()));
  for (const auto& x : s) pk.pack_int64(t(x));
}
template <class S, class F>
void column(Packer& pk, std::string_view k, const std::vector<S>& s, std::size_t width, F&& write) {
  key(pk, k);
  pk.pack_array(static_cast<std::uint32_t>(s.size() * width));
  for (const auto& x : s) write(x);
}

struct Writer {
  Packer& pk;
  void head(std::size_t fields, const Message& m, const char* type) {
    pk.pack_map(static_cast<std::uint32_t>(fields + 4));
    key(pk, "v"); pk.pack_int(kVersion);
    key(pk, "stream"); text(pk, m.stream);
    key(pk, "seq"); pk.pack_uint64(m.seq);
    key(pk, "type"); text(pk, type);
  }
  const Message& m;

  void operator()(const Hello& h) {
    head(3 + (h.has_device_T_cpf ? 1 : 0) + (h.has_list ? 1 : 0), m, "hello");
    key(pk, "dataset"); text(pk, h.dataset);
    key(pk, "device"); text(pk, h.device);
    key(pk, "world_up"); text(pk, std::string(1, h.world_up));
    if (h.has_device_T_cpf) {
      key(pk, "T_device_cpf");
      pk.pack_array(16);
      matrix(pk, h.device_T_cpf);
    }
    if (h.has_list) {
      key(pk, "has");
      pk.pack_array(static_cast<std::uint32_t>(h.has.size()));
      for (const auto& s : h.has) text(pk, s);
    }
  }
  void operator()(const PoseBatch& b) {
    head(2, m, "pose");
    times(pk, b.samples, [](const PoseSample& s) { return s.t; });
    column(pk, "T_world_device", b.samples, 16, [&](const PoseSample& s) { matrix(pk, s.world_T_device); });
  }
  void operator()(const GazeSampleBatch& b) {
    head(4, m, "gaze");
    times(pk, b.samples, [](const GazeSample& s) { return s.t; });
    column(pk, "yaw_rad", b.samples, 1, [&](const GazeSample& s) { pk.pack_double(std::atan2(s.dir.x(), s.dir.z())); });
    column(pk, "pitch_rad", b.samples, 1, [&](const GazeSample& s) { pk.pack_double(std::atan2(s.dir.y(), s.dir.z())); });
    column(pk, "depth_m", b.samples, 1, [&](const GazeSample& s) { pk.pack_double(s.depth_m); });
  }
  void operator()(const HandBatch& b) {
    head(7, m, "hands");
    times(pk, b.samples, [](const HandSample& s) { return s.t; });
    column(pk, "left_wrist", b.samples, 3, [&](const HandSample& s) { for (int i = 0; i < 3; ++i) pk.pack_double(s.left_wrist[i]); });
    column(pk, "right_wrist", b.samples, 3, [&](const HandSample& s) { for (int i = 0; i < 3; ++i) pk.pack_double(s.right_wrist[i]); });
    column(pk, "left_palm", b.samples, 3, [&](const HandSample& s) { for (int i = 0; i < 3; ++i) pk.pack_double(s.left_palm[i]); });
    column(pk, "right_palm", b.samples, 3, [&](const HandSample& s) { for (int i = 0; i < 3; ++i) pk.pack_double(s.right_palm[i]); });
    column(pk, "left_conf", b.samples, 1, [&](const HandSample& s) { pk.pack_double(s.left_valid ? 1.0 : 0.0); });
    column(pk, "right_conf", b.samples, 1, [&](const HandSample& s) { pk.pack_double(s.right_valid ? 1.0 : 0.0); });
  }
  void operator()(const ObjectInfo& o) {
    head(2 + (o.has_box ? 2 : 0), m, "object_info");
    key(pk, "uid"); pk.pack_uint64(o.uid);
    key(pk, "name"); text(pk, o.name);
    if (o.has_box) {
      key(pk, "box_min"); vec3(pk, o.box_min);
      key(pk, "box_max"); vec3(pk, o.box_max);
    }
  }
  void operator()(const ObjectStateBatch& b) {
    head(3, m, "objects");
    times(pk, b.samples, [](const ObjectState& s) { return s.t; });
    column(pk, "uid", b.samples, 1, [&](const ObjectState& s) { pk.pack_uint64(s.uid); });
    column(pk, "T_world_object", b.samples, 16, [&](const ObjectState& s) { matrix(pk, s.world_T_object); });
  }
  void operator()(const BodyBatch& b) {
    head(2, m, "body");
    times(pk, b.samples, [](const BodySample& s) { return s.t; });
    column(pk, "joints", b.samples, kBodyJoints * 3, [&](const BodySample& s) {
      for (const auto& j : s.joints) for (int i = 0; i < 3; ++i) pk.pack_double(j[i]);
    });
  }
  void operator()(const Event& e) {
    head(5 + (e.window_start != kNoTime ? 1 : 0), m, "event");
    key(pk, "t_ns"); pk.pack_int64(e.t_event);
    key(pk, "action"); text(pk, to_string(e.action));
    key(pk, "object"); text(pk, e.object);
    key(pk, "key"); text(pk, e.key);
    key(pk, "target");
    pk.pack_map(e.target.has_box ? 3 : 1);
    key(pk, "center"); vec3(pk, e.target.center);
    if (e.target.has_box) {
      key(pk, "min"); vec3(pk, e.target.min);
      key(pk, "max"); vec3(pk, e.target.max);
    }
    if (e.window_start != kNoTime) {
      key(pk, "window_start_ns"); pk.pack_int64(e.window_start);
    }
  }
  void operator()(const Bye&) { head(0, m, "bye"); }
};

}  // namespace

const char* type_name(const Body& b) {
  static const char* names[] = {"hello", "pose", "gaze", "hands", "object_info", "objects", "body", "event", "bye"};
  return names[b.index()];
}

const std::vector<std::string>& malformed_kinds() {
  static const std::vector<std::string> kinds = {"multi_frame",  "oversized",       "not_msgpack", "not_a_map",
                                                 "missing_key",  "wrong_type",      "unequal_columns",
                                                 "not_finite",   "unknown_type",    "bad_version", "bad_stream",
                                                 "bad_value"};
  return kinds;
}

bool valid_stream_id(std::string_view id) {
  if (id.empty() || id.size() > 128) return false;
  for (char c : id)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '_' || c == '-')) return false;
  return true;
}

Message decode(std::string_view bytes) {
  msgpack::object_handle oh;
  std::size_t offset = 0;
  try {
    // msgpack allocates an array's or map's elements when it reads the count, before the elements
    // arrive: 5 bytes could ask for 64 GiB (found by fuzz/live_protocol_fuzz). Every element takes
    // at least one byte and a map pair two, so no count may exceed what the message holds.
    const auto n = static_cast<std::uint32_t>(std::min<std::size_t>(bytes.size(), 0xffffffffu));
    const msgpack::unpack_limit limit(n, n / 2, n, n, n, 32);
    oh = msgpack::unpack(bytes.data(), bytes.size(), offset, nullptr, nullptr, limit);
  } catch (const std::exception& e) {
    throw Malformed("not_msgpack", fmt::format("not msgpack ({})", e.what()));
  }
  if (offset != bytes.size())
    throw Malformed("not_msgpack", fmt::format("{} bytes after the msgpack value", bytes.size() - offset));
  const msgpack::object& root = oh.get();
  if (root.type != msgpack::type::MAP) throw Malformed("not_a_map", "the message is not a msgpack map");
  Fields f(root, "", -1);
  // The stream and seq first, so every later fault is counted against its stream.
  Message m;
  m.stream = f.str("stream");
  if (!valid_stream_id(m.stream))
    throw Malformed("bad_stream", "stream id must be 1-128 characters of [A-Za-z0-9._-]");
  const std::int64_t seq = f.integer("seq");
  f.set_id(m.stream, seq);
  if (seq < 0) f.fail("bad_value", "seq must not be negative");
  m.seq = static_cast<std::uint64_t>(seq);
  const std::int64_t v = f.integer("v");
  if (v != kVersion) f.fail("bad_version", fmt::format("protocol version {} (this receiver speaks {})", v, kVersion));
  const std::string type = f.str("type");
  if (type == "hello") m.body = read_hello(f);
  else if (type == "pose") m.body = read_pose(f);
  else if (type == "gaze") m.body = read_gaze(f);
  else if (type == "hands") m.body = read_hands(f);
  else if (type == "object_info") m.body = read_object_info(f);
  else if (type == "objects") m.body = read_objects(f);
  else if (type == "body") m.body = read_body(f);
  else if (type == "event") m.body = read_event(f, m.seq);
  else if (type == "bye") m.body = Bye{};
  else f.fail("unknown_type", fmt::format("unknown type \"{}\"", type));
  return m;
}

std::string encode(const Message& m) {
  msgpack::sbuffer buf;
  Packer pk(buf);
  std::visit(Writer{pk, m}, m.body);
  return std::string(buf.data(), buf.size());
}

}  // namespace pr::live
