#include "messages/codec.hpp"

#include <algorithm>
#include <bit>
#include <cstring>
#include <fmt/format.h>
#include <msgpack.hpp>
#include <unordered_map>

namespace pr {
namespace {

static_assert(std::endian::native == std::endian::little, "codec assumes a little-endian host");

using Packer = msgpack::packer<msgpack::sbuffer>;

// ---------------------------------------------------------------- writing

void key(Packer& pk, std::string_view k) { pk.pack_str(k.size()); pk.pack_str_body(k.data(), k.size()); }

void put_bin(Packer& pk, const void* data, std::size_t bytes) {
  pk.pack_bin(static_cast<std::uint32_t>(bytes));
  pk.pack_bin_body(static_cast<const char*>(data), static_cast<std::uint32_t>(bytes));
}

template <class T>
void put_column(Packer& pk, std::string_view k, const std::vector<T>& col) {
  key(pk, k);
  put_bin(pk, col.data(), col.size() * sizeof(T));
}

void put_vec3(std::vector<double>& out, const Vec3& v) { out.insert(out.end(), {v.x(), v.y(), v.z()}); }

// Body frames as one column of frames × 22 × 3 values (Sequence, GeneratedSequence).
std::vector<double> flat_frames(const std::vector<BodyPose>& frames) {
  std::vector<double> out;
  out.reserve(frames.size() * kBodyJoints * 3);
  for (const auto& f : frames) for (const auto& j : f) put_vec3(out, j);
  return out;
}
void put_quat(std::vector<double>& out, const Quat& q) { out.insert(out.end(), {q.w(), q.x(), q.y(), q.z()}); }

void pack_vec3(Packer& pk, const Vec3& v) { pk.pack_array(3); pk.pack_double(v.x()); pk.pack_double(v.y()); pk.pack_double(v.z()); }
void pack_pose(Packer& pk, const Pose& p) {
  pk.pack_array(7);
  for (double v : {p.t.x(), p.t.y(), p.t.z(), p.q.w(), p.q.x(), p.q.y(), p.q.z()}) pk.pack_double(v);
}
void pack_target(Packer& pk, const Target& t) {
  pk.pack_map(4);
  key(pk, "center"); pack_vec3(pk, t.center);
  key(pk, "has_box"); pk.pack(t.has_box);
  key(pk, "min"); pack_vec3(pk, t.min);
  key(pk, "max"); pack_vec3(pk, t.max);
}
void pack_event(Packer& pk, const Event& e) {
  pk.pack_map(11);
  key(pk, "t_event"); pk.pack_int64(e.t_event);
  key(pk, "action"); pk.pack(to_string(e.action));
  key(pk, "object_uid"); pk.pack_uint64(e.object_uid);
  key(pk, "object"); pk.pack(e.object);
  key(pk, "key"); pk.pack(e.key);
  key(pk, "target"); pack_target(pk, e.target);
  key(pk, "window_start"); pk.pack_int64(e.window_start);
  key(pk, "annotated_prime"); pk.pack_int64(e.annotated_prime);
  key(pk, "annotated_unprimed"); pk.pack(e.annotated_unprimed);
  key(pk, "source"); pk.pack(e.source);
  key(pk, "has_location"); pk.pack(e.has_location);
}

struct PayloadWriter {
  Packer& pk;

  void operator()(const StreamInfo& s) {
    pk.pack_map(13);
    key(pk, "dataset"); pk.pack(s.dataset);
    key(pk, "recording"); pk.pack(s.recording);
    key(pk, "source"); pk.pack(s.source);
    key(pk, "world_up"); pk.pack(std::string(1, s.world_up));
    key(pk, "has_pose"); pk.pack(s.has_pose);
    key(pk, "has_gaze"); pk.pack(s.has_gaze);
    key(pk, "has_objects"); pk.pack(s.has_objects);
    key(pk, "has_body"); pk.pack(s.has_body);
    key(pk, "has_hands"); pk.pack(s.has_hands);
    key(pk, "has_events"); pk.pack(s.has_events);
    key(pk, "device_T_gaze"); pack_pose(pk, s.device_T_gaze);
    key(pk, "notes"); pk.pack(s.notes);
    key(pk, "schema"); pk.pack("primereach");
  }
  void operator()(const ObjectInfoBatch& b) {
    pk.pack_map(1);
    key(pk, "objects");
    pk.pack_array(static_cast<std::uint32_t>(b.objects.size()));
    for (const auto& o : b.objects) {
      pk.pack_map(7);
      key(pk, "uid"); pk.pack_uint64(o.uid);
      key(pk, "name"); pk.pack(o.name);
      key(pk, "category"); pk.pack(o.category);
      key(pk, "is_dynamic"); pk.pack(o.is_dynamic);
      key(pk, "has_box"); pk.pack(o.has_box);
      key(pk, "box_min"); pack_vec3(pk, o.box_min);
      key(pk, "box_max"); pack_vec3(pk, o.box_max);
    }
  }
  void operator()(const PoseBatch& b) {
    std::vector<std::int64_t> t; std::vector<double> pos, quat;
    for (const auto& s : b.samples) { t.push_back(s.t); put_vec3(pos, s.world_T_device.t); put_quat(quat, s.world_T_device.q); }
    pk.pack_map(4);
    key(pk, "n"); pk.pack_uint64(b.samples.size());
    put_column(pk, "t", t); put_column(pk, "pos", pos); put_column(pk, "quat_wxyz", quat);
  }
  void operator()(const GazeSampleBatch& b) {
    std::vector<std::int64_t> t; std::vector<double> dir, depth;
    for (const auto& s : b.samples) { t.push_back(s.t); put_vec3(dir, s.dir); depth.push_back(s.depth_m); }
    pk.pack_map(4);
    key(pk, "n"); pk.pack_uint64(b.samples.size());
    put_column(pk, "t", t); put_column(pk, "dir", dir); put_column(pk, "depth", depth);
  }
  void operator()(const GazeRayBatch& b) {
    std::vector<std::int64_t> t; std::vector<double> origin, dir, depth;
    for (const auto& s : b.samples) { t.push_back(s.t); put_vec3(origin, s.origin); put_vec3(dir, s.dir); depth.push_back(s.depth_m); }
    pk.pack_map(5);
    key(pk, "n"); pk.pack_uint64(b.samples.size());
    put_column(pk, "t", t); put_column(pk, "origin", origin); put_column(pk, "dir", dir); put_column(pk, "depth", depth);
  }
  void operator()(const ObjectStateBatch& b) {
    std::vector<std::int64_t> t; std::vector<std::uint64_t> uid; std::vector<double> pos, quat;
    for (const auto& s : b.samples) { t.push_back(s.t); uid.push_back(s.uid); put_vec3(pos, s.world_T_object.t); put_quat(quat, s.world_T_object.q); }
    pk.pack_map(5);
    key(pk, "n"); pk.pack_uint64(b.samples.size());
    put_column(pk, "t", t); put_column(pk, "uid", uid); put_column(pk, "pos", pos); put_column(pk, "quat_wxyz", quat);
  }
  void operator()(const BodyBatch& b) {
    std::vector<std::int64_t> t; std::vector<double> joints;
    for (const auto& s : b.samples) { t.push_back(s.t); for (const auto& j : s.joints) put_vec3(joints, j); }
    pk.pack_map(3);
    key(pk, "n"); pk.pack_uint64(b.samples.size());
    put_column(pk, "t", t); put_column(pk, "joints", joints);
  }
  void operator()(const HandBatch& b) {
    std::vector<std::int64_t> t; std::vector<double> lw, rw, lp, rp; std::vector<std::uint8_t> flags;
    for (const auto& s : b.samples) {
      t.push_back(s.t); put_vec3(lw, s.left_wrist); put_vec3(rw, s.right_wrist); put_vec3(lp, s.left_palm); put_vec3(rp, s.right_palm);
      flags.push_back(static_cast<std::uint8_t>((s.left_valid ? 1 : 0) | (s.right_valid ? 2 : 0) | (s.in_device_frame ? 4 : 0)));
    }
    pk.pack_map(7);
    key(pk, "n"); pk.pack_uint64(b.samples.size());
    put_column(pk, "t", t); put_column(pk, "left_wrist", lw); put_column(pk, "right_wrist", rw);
    put_column(pk, "left_palm", lp); put_column(pk, "right_palm", rp); put_column(pk, "flags", flags);
  }
  void operator()(const EventBatch& b) {
    pk.pack_map(1);
    key(pk, "events");
    pk.pack_array(static_cast<std::uint32_t>(b.events.size()));
    for (const auto& e : b.events) pack_event(pk, e);
  }
  void operator()(const Prime& p) {
    pk.pack_map(4);
    key(pk, "event"); pack_event(pk, p.event);
    key(pk, "t_prime"); pk.pack_int64(p.t_prime);
    key(pk, "kind"); pk.pack(p.kind);
    key(pk, "delta_m"); pk.pack_double(p.delta_m);
  }
  void operator()(const Discard& d) {
    pk.pack_map(3);
    key(pk, "event"); pack_event(pk, d.event);
    key(pk, "stage"); pk.pack(d.stage);
    key(pk, "reason"); pk.pack(d.reason);
  }
  void operator()(const Sequence& s) {
    const std::vector<double> joints = flat_frames(s.joints);
    // The feature encoder's fields are written only when present: older encodings stay as they were.
    pk.pack_map((s.canonical ? 16 : 12) + (s.gaze.empty() ? 0 : 1));
    key(pk, "id"); pk.pack(s.id);
    key(pk, "dataset"); pk.pack(s.dataset);
    key(pk, "recording"); pk.pack(s.recording);
    key(pk, "event"); pack_event(pk, s.event);
    key(pk, "t_prime"); pk.pack_int64(s.t_prime);
    key(pk, "prime_kind"); pk.pack(s.prime_kind);
    key(pk, "first_frame"); pk.pack_int64(s.first_frame);
    key(pk, "prime_frame"); pk.pack_int32(s.prime_frame);
    key(pk, "n_frames"); pk.pack_int32(s.n_frames);
    key(pk, "n_joint_frames"); pk.pack_uint64(s.joints.size());
    put_column(pk, "joints", joints);
    key(pk, "text"); pk.pack(s.text);
    if (s.canonical) {
      key(pk, "canonical_transform");
      pk.pack_array(7);
      for (double v : s.canonical_transform) pk.pack_double(v);
      key(pk, "n_features"); pk.pack_uint64(s.features.size());
      put_column(pk, "features", s.features);
      put_column(pk, "conditions", s.conditions);
    }
    if (!s.gaze.empty()) put_column(pk, "gaze", s.gaze);
  }
  void operator()(const GeneratedSequence& g) {
    const std::vector<double> joints = flat_frames(g.joints);
    pk.pack_map(9);
    key(pk, "id"); pk.pack(g.id);
    key(pk, "dataset"); pk.pack(g.dataset);
    key(pk, "recording"); pk.pack(g.recording);
    key(pk, "method"); pk.pack(g.method);
    key(pk, "condition"); pk.pack(g.condition);
    key(pk, "n_frames"); pk.pack_uint64(g.joints.size());
    put_column(pk, "joints", joints);
    key(pk, "dno_iterations"); pk.pack_int32(g.dno_iterations);
    key(pk, "goal_distance_m"); pk.pack_double(g.goal_distance_m);
  }
  void operator()(const EndOfStream& e) {
    pk.pack_map(3);
    key(pk, "recording"); pk.pack(e.recording);
    key(pk, "end_of_link"); pk.pack(e.end_of_link);
    key(pk, "counters");
    pk.pack_map(static_cast<std::uint32_t>(e.counters.size()));
    for (const auto& [k, v] : e.counters) { key(pk, k); pk.pack_int64(v); }
  }
  void operator()(const ErrorReport& e) {
    pk.pack_map(4);
    key(pk, "node"); pk.pack(e.node);
    key(pk, "where"); pk.pack(e.where);
    key(pk, "message"); pk.pack(e.message);
    key(pk, "fatal"); pk.pack(e.fatal);
  }
};

// ---------------------------------------------------------------- reading

[[noreturn]] void fail(const std::string& what) { throw DecodeError(what); }

const char* kind_name(msgpack::type::object_type t) {
  switch (t) {
    case msgpack::type::NIL: return "nil";
    case msgpack::type::BOOLEAN: return "bool";
    case msgpack::type::POSITIVE_INTEGER: case msgpack::type::NEGATIVE_INTEGER: return "integer";
    case msgpack::type::FLOAT32: case msgpack::type::FLOAT64: return "float";
    case msgpack::type::STR: return "string";
    case msgpack::type::BIN: return "binary";
    case msgpack::type::ARRAY: return "array";
    case msgpack::type::MAP: return "map";
    default: return "ext";
  }
}

/// A msgpack map viewed by key. Unknown keys are ignored (newer writers); missing keys take
/// defaults (older writers) unless required.
class MapView {
 public:
  MapView(const msgpack::object& o, std::string ctx) : ctx_(std::move(ctx)) {
    if (o.type != msgpack::type::MAP) fail(fmt::format("{}: expected a map, got {}", ctx_, kind_name(o.type)));
    for (std::uint32_t i = 0; i < o.via.map.size; ++i) {
      const auto& kv = o.via.map.ptr[i];
      if (kv.key.type != msgpack::type::STR) fail(fmt::format("{}: map key is not a string", ctx_));
      fields_.emplace(std::string(kv.key.via.str.ptr, kv.key.via.str.size), &kv.val);
    }
  }
  const msgpack::object* find(const char* k) const {
    auto it = fields_.find(k);
    return it == fields_.end() ? nullptr : it->second;
  }
  const msgpack::object& need(const char* k) const {
    const auto* o = find(k);
    if (!o) fail(fmt::format("{}: missing field '{}'", ctx_, k));
    return *o;
  }
  std::string where(const char* k) const { return ctx_ + "." + k; }

  std::int64_t i64(const char* k, std::int64_t def = 0) const {
    const auto* o = find(k);
    if (!o) return def;
    if (o->type == msgpack::type::POSITIVE_INTEGER) {
      if (o->via.u64 > static_cast<std::uint64_t>(INT64_MAX)) fail(where(k) + ": integer out of range");
      return static_cast<std::int64_t>(o->via.u64);
    }
    if (o->type == msgpack::type::NEGATIVE_INTEGER) return o->via.i64;
    fail(fmt::format("{}: expected integer, got {}", where(k), kind_name(o->type)));
  }
  std::uint64_t u64(const char* k, std::uint64_t def = 0) const {
    const auto* o = find(k);
    if (!o) return def;
    if (o->type != msgpack::type::POSITIVE_INTEGER) fail(fmt::format("{}: expected unsigned integer, got {}", where(k), kind_name(o->type)));
    return o->via.u64;
  }
  double f64(const char* k, double def = 0) const {
    const auto* o = find(k);
    if (!o) return def;
    if (o->type == msgpack::type::FLOAT64 || o->type == msgpack::type::FLOAT32) return o->via.f64;
    if (o->type == msgpack::type::POSITIVE_INTEGER) return static_cast<double>(o->via.u64);
    if (o->type == msgpack::type::NEGATIVE_INTEGER) return static_cast<double>(o->via.i64);
    fail(fmt::format("{}: expected number, got {}", where(k), kind_name(o->type)));
  }
  bool boolean(const char* k, bool def = false) const {
    const auto* o = find(k);
    if (!o) return def;
    if (o->type != msgpack::type::BOOLEAN) fail(fmt::format("{}: expected bool, got {}", where(k), kind_name(o->type)));
    return o->via.boolean;
  }
  std::string str(const char* k, std::string def = {}) const {
    const auto* o = find(k);
    if (!o) return def;
    if (o->type != msgpack::type::STR) fail(fmt::format("{}: expected string, got {}", where(k), kind_name(o->type)));
    return std::string(o->via.str.ptr, o->via.str.size);
  }
  /// A binary column of exactly `count` elements of T.
  template <class T>
  std::vector<T> column(const char* k, std::size_t count) const {
    // Sizes are checked against the bytes present before anything is allocated.
    const auto* o = find(k);
    if (!o) {
      if (count == 0) return {};
      fail(where(k) + ": missing column");
    }
    if (o->type != msgpack::type::BIN) fail(fmt::format("{}: expected binary column, got {}", where(k), kind_name(o->type)));
    if (count > o->via.bin.size / sizeof(T) || o->via.bin.size != count * sizeof(T))
      fail(fmt::format("{}: column has {} bytes, expected {} x {}", where(k), o->via.bin.size, count, sizeof(T)));
    std::vector<T> out(count);
    if (count) std::memcpy(out.data(), o->via.bin.ptr, count * sizeof(T));
    return out;
  }
  std::int32_t i32(const char* k) const {
    const std::int64_t v = i64(k);
    if (v < INT32_MIN || v > INT32_MAX) fail(where(k) + ": value out of range");
    return static_cast<std::int32_t>(v);
  }
  const std::string& ctx() const { return ctx_; }

 private:
  std::string ctx_;
  std::unordered_map<std::string, const msgpack::object*> fields_;
};

std::vector<double> doubles(const msgpack::object& o, std::size_t n, const std::string& ctx) {
  if (o.type != msgpack::type::ARRAY || o.via.array.size != n) fail(fmt::format("{}: expected an array of {} numbers", ctx, n));
  std::vector<double> v(n);
  for (std::size_t i = 0; i < n; ++i) {
    const auto& e = o.via.array.ptr[i];
    if (e.type == msgpack::type::FLOAT64 || e.type == msgpack::type::FLOAT32) v[i] = e.via.f64;
    else if (e.type == msgpack::type::POSITIVE_INTEGER) v[i] = static_cast<double>(e.via.u64);
    else if (e.type == msgpack::type::NEGATIVE_INTEGER) v[i] = static_cast<double>(e.via.i64);
    else fail(fmt::format("{}[{}]: expected number", ctx, i));
  }
  return v;
}
Vec3 vec3_of(const MapView& m, const char* k) {
  const auto* o = m.find(k);
  if (!o) return Vec3::Zero();
  auto v = doubles(*o, 3, m.where(k));
  return {v[0], v[1], v[2]};
}
Pose pose_of(const MapView& m, const char* k) {
  const auto* o = m.find(k);
  if (!o) return {};
  auto v = doubles(*o, 7, m.where(k));
  return {Vec3(v[0], v[1], v[2]), Quat(v[3], v[4], v[5], v[6])};
}
Target target_of(const msgpack::object& o, const std::string& ctx) {
  MapView m(o, ctx);
  Target t;
  t.center = vec3_of(m, "center");
  t.has_box = m.boolean("has_box");
  t.min = vec3_of(m, "min");
  t.max = vec3_of(m, "max");
  return t;
}
Action action_of(const std::string& s, const std::string& ctx) {
  if (s == "pick") return Action::kPick;
  if (s == "put") return Action::kPut;
  fail(fmt::format("{}: unknown action '{}'", ctx, s));
}
Event event_of(const msgpack::object& o, const std::string& ctx) {
  MapView m(o, ctx);
  Event e;
  e.t_event = m.i64("t_event");
  e.action = action_of(m.str("action", "pick"), m.where("action"));
  e.object_uid = m.u64("object_uid");
  e.object = m.str("object");
  e.key = m.str("key");
  if (const auto* t = m.find("target")) e.target = target_of(*t, m.where("target"));
  e.window_start = m.i64("window_start", kNoTime);
  e.annotated_prime = m.i64("annotated_prime", kNoTime);
  e.annotated_unprimed = m.boolean("annotated_unprimed");
  e.source = m.str("source");
  e.has_location = m.boolean("has_location", true);
  return e;
}

Vec3 vec3_at(const std::vector<double>& v, std::size_t i) { return {v[3 * i], v[3 * i + 1], v[3 * i + 2]}; }

std::vector<BodyPose> frames_of(const std::vector<double>& column, std::size_t frames) {
  std::vector<BodyPose> out(frames);
  for (std::size_t f = 0; f < frames; ++f)
    for (int j = 0; j < kBodyJoints; ++j) out[f][j] = vec3_at(column, f * kBodyJoints + j);
  return out;
}
Quat quat_at(const std::vector<double>& v, std::size_t i) { return Quat(v[4 * i], v[4 * i + 1], v[4 * i + 2], v[4 * i + 3]); }

/// Sample count of a batch, bounded by what the payload's bytes could possibly hold.
std::size_t count_of(const MapView& m, std::size_t payload_bytes) {
  std::uint64_t n = m.u64("n");
  if (n > payload_bytes / 8 + 1) fail(fmt::format("{}: sample count {} exceeds what {} bytes can hold", m.ctx(), n, payload_bytes));
  return static_cast<std::size_t>(n);
}

Payload decode_body(MsgType type, const msgpack::object& o, std::size_t bytes) {
  const std::string ctx = to_string(type);
  switch (type) {
    case MsgType::kStreamInfo: {
      MapView m(o, ctx);
      StreamInfo s;
      s.dataset = m.str("dataset");
      s.recording = m.str("recording");
      s.source = m.str("source");
      std::string up = m.str("world_up", "y");
      if (up != "y" && up != "z") fail(ctx + ".world_up: must be 'y' or 'z'");
      s.world_up = up[0];
      s.has_pose = m.boolean("has_pose");
      s.has_gaze = m.boolean("has_gaze");
      s.has_objects = m.boolean("has_objects");
      s.has_body = m.boolean("has_body");
      s.has_hands = m.boolean("has_hands");
      s.has_events = m.boolean("has_events");
      s.device_T_gaze = pose_of(m, "device_T_gaze");
      s.notes = m.str("notes");
      return s;
    }
    case MsgType::kObjectInfo: {
      MapView m(o, ctx);
      ObjectInfoBatch b;
      const auto& arr = m.need("objects");
      if (arr.type != msgpack::type::ARRAY) fail(ctx + ".objects: expected an array");
      for (std::uint32_t i = 0; i < arr.via.array.size; ++i) {
        MapView om(arr.via.array.ptr[i], fmt::format("{}.objects[{}]", ctx, i));
        ObjectInfo oi;
        oi.uid = om.u64("uid");
        oi.name = om.str("name");
        oi.category = om.str("category");
        oi.is_dynamic = om.boolean("is_dynamic");
        oi.has_box = om.boolean("has_box");
        oi.box_min = vec3_of(om, "box_min");
        oi.box_max = vec3_of(om, "box_max");
        b.objects.push_back(std::move(oi));
      }
      return b;
    }
    case MsgType::kPose: {
      MapView m(o, ctx);
      std::size_t n = count_of(m, bytes);
      auto t = m.column<std::int64_t>("t", n);
      auto pos = m.column<double>("pos", 3 * n);
      auto quat = m.column<double>("quat_wxyz", 4 * n);
      PoseBatch b;
      b.samples.resize(n);
      for (std::size_t i = 0; i < n; ++i) b.samples[i] = {t[i], {vec3_at(pos, i), quat_at(quat, i)}};
      return b;
    }
    case MsgType::kGazeSample: {
      MapView m(o, ctx);
      std::size_t n = count_of(m, bytes);
      auto t = m.column<std::int64_t>("t", n);
      auto dir = m.column<double>("dir", 3 * n);
      auto depth = m.column<double>("depth", n);
      GazeSampleBatch b;
      b.samples.resize(n);
      for (std::size_t i = 0; i < n; ++i) b.samples[i] = {t[i], vec3_at(dir, i), depth[i]};
      return b;
    }
    case MsgType::kGazeRay: {
      MapView m(o, ctx);
      std::size_t n = count_of(m, bytes);
      auto t = m.column<std::int64_t>("t", n);
      auto origin = m.column<double>("origin", 3 * n);
      auto dir = m.column<double>("dir", 3 * n);
      auto depth = m.column<double>("depth", n);
      GazeRayBatch b;
      b.samples.resize(n);
      for (std::size_t i = 0; i < n; ++i) b.samples[i] = {t[i], vec3_at(origin, i), vec3_at(dir, i), depth[i]};
      return b;
    }
    case MsgType::kObjectState: {
      MapView m(o, ctx);
      std::size_t n = count_of(m, bytes);
      auto t = m.column<std::int64_t>("t", n);
      auto uid = m.column<std::uint64_t>("uid", n);
      auto pos = m.column<double>("pos", 3 * n);
      auto quat = m.column<double>("quat_wxyz", 4 * n);
      ObjectStateBatch b;
      b.samples.resize(n);
      for (std::size_t i = 0; i < n; ++i) b.samples[i] = {t[i], uid[i], {vec3_at(pos, i), quat_at(quat, i)}};
      return b;
    }
    case MsgType::kBody: {
      MapView m(o, ctx);
      std::size_t n = count_of(m, bytes);
      auto t = m.column<std::int64_t>("t", n);
      auto joints = m.column<double>("joints", n * kBodyJoints * 3);
      BodyBatch b;
      b.samples.resize(n);
      for (std::size_t i = 0; i < n; ++i) {
        b.samples[i].t = t[i];
        for (int j = 0; j < kBodyJoints; ++j) b.samples[i].joints[j] = vec3_at(joints, i * kBodyJoints + j);
      }
      return b;
    }
    case MsgType::kHand: {
      MapView m(o, ctx);
      std::size_t n = count_of(m, bytes);
      auto t = m.column<std::int64_t>("t", n);
      auto lw = m.column<double>("left_wrist", 3 * n);
      auto rw = m.column<double>("right_wrist", 3 * n);
      auto lp = m.column<double>("left_palm", 3 * n);
      auto rp = m.column<double>("right_palm", 3 * n);
      auto flags = m.column<std::uint8_t>("flags", n);
      HandBatch b;
      b.samples.resize(n);
      for (std::size_t i = 0; i < n; ++i) {
        auto& s = b.samples[i];
        s.t = t[i];
        s.left_wrist = vec3_at(lw, i); s.right_wrist = vec3_at(rw, i);
        s.left_palm = vec3_at(lp, i); s.right_palm = vec3_at(rp, i);
        s.left_valid = flags[i] & 1; s.right_valid = flags[i] & 2; s.in_device_frame = flags[i] & 4;
      }
      return b;
    }
    case MsgType::kEvent: {
      MapView m(o, ctx);
      const auto& arr = m.need("events");
      if (arr.type != msgpack::type::ARRAY) fail(ctx + ".events: expected an array");
      EventBatch b;
      for (std::uint32_t i = 0; i < arr.via.array.size; ++i)
        b.events.push_back(event_of(arr.via.array.ptr[i], fmt::format("{}.events[{}]", ctx, i)));
      return b;
    }
    case MsgType::kPrime: {
      MapView m(o, ctx);
      Prime p;
      p.event = event_of(m.need("event"), m.where("event"));
      p.t_prime = m.i64("t_prime");
      p.kind = m.str("kind");
      p.delta_m = m.f64("delta_m");
      return p;
    }
    case MsgType::kDiscard: {
      MapView m(o, ctx);
      Discard d;
      d.event = event_of(m.need("event"), m.where("event"));
      d.stage = m.str("stage");
      d.reason = m.str("reason");
      return d;
    }
    case MsgType::kSequence: {
      MapView m(o, ctx);
      Sequence s;
      s.id = m.str("id");
      s.dataset = m.str("dataset");
      s.recording = m.str("recording");
      s.event = event_of(m.need("event"), m.where("event"));
      s.t_prime = m.i64("t_prime");
      s.prime_kind = m.str("prime_kind");
      s.first_frame = m.i64("first_frame");
      s.prime_frame = m.i32("prime_frame");
      s.n_frames = m.i32("n_frames");
      std::uint64_t frames = m.u64("n_joint_frames");
      if (frames > bytes / (kBodyJoints * 3 * 8) + 1) fail(ctx + ": joint frame count exceeds the payload size");
      s.joints = frames_of(m.column<double>("joints", frames * kBodyJoints * 3), frames);
      s.text = m.str("text");
      if (const auto* ct = m.find("canonical_transform")) {
        auto v = doubles(*ct, 7, m.where("canonical_transform"));
        s.canonical = true;
        std::copy(v.begin(), v.end(), s.canonical_transform.begin());
        const std::uint64_t nf = m.u64("n_features");
        if (nf > bytes / 8 + 1) fail(ctx + ": feature count exceeds the payload size");
        s.features = m.column<double>("features", nf);
        s.conditions = m.column<double>("conditions", 201);
      }
      if (m.find("gaze")) s.gaze = m.column<double>("gaze", static_cast<std::size_t>(std::max(0, s.n_frames)) * 3);
      return s;
    }
    case MsgType::kGenerated: {
      MapView m(o, ctx);
      GeneratedSequence g;
      g.id = m.str("id");
      g.dataset = m.str("dataset");
      g.recording = m.str("recording");
      g.method = m.str("method");
      g.condition = m.str("condition");
      const std::uint64_t frames = m.u64("n_frames");
      if (frames > bytes / (kBodyJoints * 3 * 8) + 1) fail(ctx + ": frame count exceeds the payload size");
      g.joints = frames_of(m.column<double>("joints", frames * kBodyJoints * 3), frames);
      g.dno_iterations = m.i32("dno_iterations");
      g.goal_distance_m = m.f64("goal_distance_m");
      return g;
    }
    case MsgType::kEndOfStream: {
      MapView m(o, ctx);
      EndOfStream e{m.str("recording"), m.boolean("end_of_link"), {}};
      if (const auto* c = m.find("counters")) {
        MapView cm(*c, m.where("counters"));  // checks: a map with string keys
        for (std::uint32_t i = 0; i < c->via.map.size; ++i) {
          const auto& kv = c->via.map.ptr[i];
          std::string k(kv.key.via.str.ptr, kv.key.via.str.size);
          if (kv.val.type == msgpack::type::POSITIVE_INTEGER && kv.val.via.u64 <= static_cast<std::uint64_t>(INT64_MAX))
            e.counters[k] = static_cast<std::int64_t>(kv.val.via.u64);
          else if (kv.val.type == msgpack::type::NEGATIVE_INTEGER)
            e.counters[k] = kv.val.via.i64;
          else
            fail(fmt::format("{}.{}: expected integer, got {}", m.where("counters"), k, kind_name(kv.val.type)));
        }
      }
      return e;
    }
    case MsgType::kError: {
      MapView m(o, ctx);
      return ErrorReport{m.str("node"), m.str("where"), m.str("message"), m.boolean("fatal")};
    }
  }
  fail(fmt::format("unknown message type {}", static_cast<int>(type)));
}

bool known_type(std::uint16_t t) {
  return (t >= 1 && t <= 13) || t == 100 || t == 101;
}

msgpack::object_handle unpack_checked(std::string_view bytes, std::size_t max_bytes, const char* what) {
  if (bytes.empty()) fail(fmt::format("{} is empty", what));
  if (bytes.size() > max_bytes) fail(fmt::format("{} is {} bytes, over the limit of {}", what, bytes.size(), max_bytes));
  // Bounds on containers stop a few corrupt bytes from asking for huge allocations: msgpack
  // allocates an array's or map's elements when it reads the count, before the elements, and
  // every element takes at least one byte (a pair two), so no count may exceed what the bytes hold.
  const auto n = static_cast<std::uint32_t>(std::min<std::size_t>(bytes.size(), 1u << 20));
  msgpack::unpack_limit limit(n, std::min<std::uint32_t>(n / 2, 1u << 12), 1u << 24, max_bytes, 0, 16);
  std::size_t off = 0;
  msgpack::object_handle oh;
  try {
    oh = msgpack::unpack(bytes.data(), bytes.size(), off, nullptr, nullptr, limit);
  } catch (const std::exception& e) {
    fail(fmt::format("{} is not valid msgpack ({})", what, e.what()));
  }
  if (off != bytes.size()) fail(fmt::format("{} has {} trailing bytes", what, bytes.size() - off));
  return oh;
}

}  // namespace

namespace {
std::string encode_header_fields(const Header& h, std::uint64_t link) {
  msgpack::sbuffer buf;
  Packer pk(&buf);
  pk.pack_array(link ? 8 : 7);
  pk.pack_uint16(h.type);
  pk.pack_uint16(h.version);
  pk.pack_uint64(h.stream);
  pk.pack_uint64(h.seq);
  pk.pack_int64(h.t_capture);
  pk.pack_int64(h.t_emit);
  pk.pack_uint32(h.flags);
  if (link) pk.pack_uint64(link);
  return std::string(buf.data(), buf.size());
}
}  // namespace

std::string encode_header(const Header& h) { return encode_header_fields(h, 0); }

std::string encode_payload(const Payload& p) {
  msgpack::sbuffer buf;
  Packer pk(&buf);
  std::visit(PayloadWriter{pk}, p);
  return std::string(buf.data(), buf.size());
}

EncodedEnvelope encode(const Envelope& env) { return encode(env, 0); }

EncodedEnvelope encode(const Envelope& env, std::uint64_t link) {
  if (!env.payload) throw std::invalid_argument("encode: envelope has no payload");
  Header h = env.header;
  h.type = static_cast<std::uint16_t>(type_of(*env.payload));
  h.version = kSchemaVersion;
  return {encode_header_fields(h, link), encode_payload(*env.payload)};
}

EncodedEnvelope encode_link_control(std::uint16_t type, std::uint64_t link, const LinkControl& c) {
  if (!is_link_control(type)) throw std::invalid_argument("encode_link_control: not a link control type");
  Header h;
  h.type = type;
  h.version = 1;
  msgpack::sbuffer buf;
  Packer pk(&buf);
  if (type == kLinkHello) {
    pk.pack_map(4);
    key(pk, "name"); pk.pack(c.name);
    key(pk, "host"); pk.pack(c.host);
    key(pk, "pid"); pk.pack_int64(c.pid);
    key(pk, "heartbeat_s"); pk.pack_double(c.heartbeat_s);
  } else {
    pk.pack_map(1);
    key(pk, "sent"); pk.pack_int64(c.sent);
  }
  return {encode_header_fields(h, link), std::string(buf.data(), buf.size())};
}

LinkControl decode_link_control(std::string_view payload) {
  auto oh = unpack_checked(payload, 1u << 16, "link control payload");
  MapView m(oh.get(), "link control");
  LinkControl c;
  c.name = m.str("name");
  c.host = m.str("host");
  c.pid = m.i64("pid");
  c.heartbeat_s = m.f64("heartbeat_s");
  c.sent = m.i64("sent");
  return c;
}

Header decode_header(std::string_view bytes) {
  std::uint64_t link = 0;
  return decode_header(bytes, link);
}

Header decode_header(std::string_view bytes, std::uint64_t& link) {
  auto oh = unpack_checked(bytes, 1024, "header");
  const auto& o = oh.get();
  // Older headers may be shorter, newer ones longer: read what is there, need the first four.
  if (o.type != msgpack::type::ARRAY || o.via.array.size < 4)
    fail("header: expected an array of at least 4 fields");
  auto uint_at = [&](std::uint32_t i, std::uint64_t max) -> std::uint64_t {
    if (i >= o.via.array.size) return 0;
    const auto& e = o.via.array.ptr[i];
    if (e.type != msgpack::type::POSITIVE_INTEGER || e.via.u64 > max) fail(fmt::format("header field {} is out of range", i));
    return e.via.u64;
  };
  auto int_at = [&](std::uint32_t i) -> std::int64_t {
    if (i >= o.via.array.size) return 0;
    const auto& e = o.via.array.ptr[i];
    if (e.type == msgpack::type::NEGATIVE_INTEGER) return e.via.i64;
    if (e.type == msgpack::type::POSITIVE_INTEGER && e.via.u64 <= static_cast<std::uint64_t>(INT64_MAX))
      return static_cast<std::int64_t>(e.via.u64);
    fail(fmt::format("header field {} is not an integer", i));
  };
  Header h;
  h.type = static_cast<std::uint16_t>(uint_at(0, 0xffff));
  h.version = static_cast<std::uint16_t>(uint_at(1, 0xffff));
  h.stream = uint_at(2, UINT64_MAX);
  h.seq = uint_at(3, UINT64_MAX);
  h.t_capture = int_at(4);
  h.t_emit = int_at(5);
  h.flags = static_cast<std::uint32_t>(uint_at(6, 0xffffffff));
  // Field 7, the zmq link id: anything but an unsigned integer there reads as "no link" (forward
  // compatible with headers that put something else after field 6).
  link = 0;
  if (o.via.array.size > 7 && o.via.array.ptr[7].type == msgpack::type::POSITIVE_INTEGER) link = o.via.array.ptr[7].via.u64;
  return h;
}

Envelope decode(std::string_view header, std::string_view payload, std::size_t max_bytes) {
  Envelope env;
  env.header = decode_header(header);
  const auto where = fmt::format("stream {} seq {}", env.header.stream, env.header.seq);
  if (!known_type(env.header.type)) fail(fmt::format("{}: unknown message type {}", where, env.header.type));
  if (env.header.version == 0 || env.header.version > kSchemaVersion)
    fail(fmt::format("{}: {} schema version {} is not supported (this build reads up to {})", where,
                     to_string(static_cast<MsgType>(env.header.type)), env.header.version, kSchemaVersion));
  try {
    auto oh = unpack_checked(payload, max_bytes, "payload");
    env.payload = std::make_shared<const Payload>(
        decode_body(static_cast<MsgType>(env.header.type), oh.get(), payload.size()));
  } catch (const DecodeError& e) {
    fail(fmt::format("{}: {}", where, e.what()));
  }
  return env;
}

}  // namespace pr
