// msgpack codec: round trips of every payload type, golden bytes of schema v1 (tests/testdata/golden_v1),
// hostile input (always DecodeError, never a crash) and forward compatibility with newer writers.
//
// Regenerate the golden files after a deliberate format change (a new schema version, really):
//   PR_WRITE_GOLDEN=1 ./tests/codec_test --gtest_filter='Golden*'
#include "messages/codec.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>
#include <msgpack.hpp>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <limits>
#include <random>
#include <set>

#include "util/test_util.hpp"

namespace pr {
namespace codec_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

namespace fs = std::filesystem;

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();

// ------------------------------------------------------------------ canonical values

// Joint j of frame k: distinct, non-round values so a swapped index or axis shows.
BodyPose body_pose(int k) {
  BodyPose p;
  for (int j = 0; j < kBodyJoints; ++j)
    p[j] = Vec3(0.125 * j + k, -0.5 * j - 0.01 * k, 1.0 / (j + 1) + 1e-3 * k);
  return p;
}

Target box_target() { return Target::box(Vec3(-0.25, 0.75, 1.5), Vec3(0.125, 1.0, 1.75)); }
Target point_target() { return Target::point(Vec3(0.3, -1.25, 2.0)); }

Event event_a() {
  Event e;
  e.t_event = 12'345'678'901;
  e.action = Action::kPut;
  e.object_uid = 0xfedcba9876543210ull;
  e.object = "mug";
  e.key = "mug@12.345";
  e.target = box_target();
  e.window_start = -2'000'000'000;  // negative time
  e.annotated_prime = kNoTime;
  e.annotated_unprimed = true;
  e.source = "annotation";
  e.has_location = false;
  return e;
}

Event event_b() {
  Event e;
  e.t_event = -1;
  e.action = Action::kPick;
  e.object_uid = 3;
  e.object = "wrist";
  e.key = "";
  e.target = point_target();
  e.window_start = kNoTime;
  e.annotated_prime = 9'000'000'000;
  e.source = "reach";
  return e;
}

StreamInfo stream_info() {
  StreamInfo s;
  s.dataset = "hot3d";
  s.recording = "P0001_10a27bf7";
  s.source = "/data/hot3d/P0001_10a27bf7";
  s.world_up = 'z';
  s.has_pose = true;
  s.has_gaze = true;
  s.has_objects = false;
  s.has_body = true;
  s.has_hands = false;
  s.has_events = true;
  s.device_T_gaze = {Vec3(0.01, -0.02, 0.03), Quat(0.5, 0.5, -0.5, 0.5)};
  s.notes = "depth from vergence; \"quoted\" notes\n2nd line";
  return s;
}

ObjectInfoBatch object_info() {
  ObjectInfoBatch b;
  b.objects.push_back({1, "mug", "kitchenware", true, true, Vec3(-0.05, -0.05, 0), Vec3(0.05, 0.05, 0.1)});
  b.objects.push_back(
      {0xffffffffffffffffull, "table", "furniture", false, false, Vec3::Zero(), Vec3::Zero()});
  b.objects.push_back({42, "", "", false, true, Vec3(-1, -2, -3), Vec3(1, 2, 3)});
  return b;
}

PoseBatch pose_batch() {
  PoseBatch b;
  b.samples.push_back({-3'000'000'000, {Vec3(1, 2, 3), Quat(1, 0, 0, 0)}});
  b.samples.push_back({0, {Vec3(-0.5, 0.25, 1e-9), Quat(0.7071067811865476, 0, 0.7071067811865476, 0)}});
  b.samples.push_back({1'000'000'033, {Vec3(1e6, -1e-6, 0), Quat(0.5, -0.5, 0.5, -0.5)}});
  return b;
}

GazeSampleBatch gaze_sample_batch() {
  GazeSampleBatch b;
  b.samples.push_back({-16'666'667, Vec3(0, 0, 1), 1.25});
  b.samples.push_back({0, Vec3(0.6, 0, 0.8), kNaN});  // unknown depth
  b.samples.push_back({16'666'667, Vec3(-0.28, 0.96, 0), 0.0});
  b.samples.push_back({33'333'333, Vec3(0, -0.6, -0.8), 3.5});
  return b;
}

GazeRayBatch gaze_ray_batch() {
  GazeRayBatch b;
  b.samples.push_back({5, Vec3(0.1, 1.6, -0.2), Vec3(0, 0, 1), 2.0});
  b.samples.push_back({-7, Vec3(-3, 0, 0.5), Vec3(0.8, -0.6, 0), kNaN});
  return b;
}

ObjectStateBatch object_state_batch() {
  ObjectStateBatch b;
  b.samples.push_back({100, 1, {Vec3(0.5, 0.75, 0.9), Quat(1, 0, 0, 0)}});
  b.samples.push_back({100, 0xffffffffffffffffull, {Vec3(-1, -2, -3), Quat(0, 1, 0, 0)}});
  b.samples.push_back({-200, 7, {Vec3(4, 5, 6), Quat(0.5, 0.5, 0.5, 0.5)}});
  return b;
}

BodyBatch body_batch() {
  BodyBatch b;
  for (int k = 0; k < 3; ++k) b.samples.push_back({-50'000'000 + k * 50'000'000LL, body_pose(k)});
  return b;
}

HandBatch hand_batch() {
  HandBatch b;
  // Every combination of the three flags, so a shifted bit shows.
  for (int f = 0; f < 8; ++f) {
    HandSample s;
    s.t = -4 + f;
    s.left_wrist = Vec3(f, 0.1, 0.2);
    s.right_wrist = Vec3(-f, 0.3, 0.4);
    s.left_palm = Vec3(0.5, f * 0.5, 0.6);
    s.right_palm = Vec3(0.7, 0.8, -f * 0.25);
    s.left_valid = f & 1;
    s.right_valid = f & 2;
    s.in_device_frame = f & 4;
    b.samples.push_back(s);
  }
  return b;
}

EventBatch event_batch() { return {{event_a(), event_b()}}; }

Prime prime() { return {event_a(), 10'500'000'000, "near_miss", 0.0375}; }

Discard discard() { return {event_b(), "prime_detector", "gaze never on the target in [t_e - 10 s, t_e]"}; }

Sequence sequence() {
  Sequence s;
  s.id = "hot3d_P0001_0007";
  s.dataset = "hot3d";
  s.recording = "P0001_10a27bf7";
  s.event = event_a();
  s.t_prime = -750'000'000;
  s.prime_kind = "hit";
  s.first_frame = -3;  // negative: clipped/odd values must survive too
  s.prime_frame = 40;
  s.n_frames = 3;
  for (int k = 0; k < s.n_frames + 2; ++k) s.joints.push_back(body_pose(k));
  s.text = "The person moves across and puts an object.";
  return s;
}

GeneratedSequence generated() {
  GeneratedSequence g;
  g.id = "hot3d_P0001_0007";
  g.dataset = "hot3d";
  g.recording = "P0001_10a27bf7";
  g.method = "P&R w/ L_opt";
  g.condition = "object-location";
  for (int k = 0; k < 3; ++k) g.joints.push_back(body_pose(k));
  g.dno_iterations = 17;
  g.goal_distance_m = 0.0625;
  return g;
}

EndOfStream end_of_stream() {
  EndOfStream e;
  e.recording = "P0001_10a27bf7";
  e.end_of_link = true;
  e.counters = {{"gaze_projector.dropped_outside_trajectory", 7},
                {"prime_detector.discarded", -2},
                {"reader.rows", 123'456'789'012LL},
                {"z.min", std::numeric_limits<std::int64_t>::min()}};
  return e;
}

ErrorReport error_report() {
  return {"mps_reader", "eye_gaze.csv:12", "column 'depth_m': not a number 'x'", true};
}

// One canonical payload per type, in MsgType order.
std::vector<Payload> canonical_payloads() {
  return {stream_info(),    object_info(),
          pose_batch(),     gaze_sample_batch(),
          gaze_ray_batch(), object_state_batch(),
          body_batch(),     hand_batch(),
          event_batch(),    prime(),
          discard(),        sequence(),
          generated(),      end_of_stream(),
          error_report()};
}

Header canonical_header(const Payload& p) {
  Header h;
  h.type = static_cast<std::uint16_t>(type_of(p));
  h.version = kSchemaVersion;
  h.stream = 0x0123456789abcdefull;
  h.seq = 1000 + h.type;
  h.t_capture = -5'000'000'000;
  h.t_emit = 1'700'000'000'123'456'789LL;
  h.flags = kFlagReplay;
  return h;
}

Envelope envelope_of(const Payload& p, const Header& h) {
  Envelope e;
  e.header = h;
  e.payload = std::make_shared<const Payload>(p);
  return e;
}

// ------------------------------------------------------------------ comparison

bool same_double(double a, double b) { return std::isnan(a) ? std::isnan(b) : a == b; }

// Payload equality where NaN depths compare equal (operator== would say NaN != NaN).
bool same_payload(const Payload& a, const Payload& b) {
  if (a.index() != b.index()) return false;
  if (const auto* x = std::get_if<GazeSampleBatch>(&a)) {
    const auto& y = std::get<GazeSampleBatch>(b);
    if (x->samples.size() != y.samples.size()) return false;
    for (std::size_t i = 0; i < x->samples.size(); ++i) {
      const auto &s = x->samples[i], &r = y.samples[i];
      if (s.t != r.t || s.dir != r.dir || !same_double(s.depth_m, r.depth_m)) return false;
    }
    return true;
  }
  if (const auto* x = std::get_if<GazeRayBatch>(&a)) {
    const auto& y = std::get<GazeRayBatch>(b);
    if (x->samples.size() != y.samples.size()) return false;
    for (std::size_t i = 0; i < x->samples.size(); ++i) {
      const auto &s = x->samples[i], &r = y.samples[i];
      if (s.t != r.t || s.origin != r.origin || s.dir != r.dir || !same_double(s.depth_m, r.depth_m))
        return false;
    }
    return true;
  }
  return a == b;
}

std::string type_name(const Payload& p) { return to_string(type_of(p)); }

// ------------------------------------------------------------------ hand-built msgpack

struct Mp {
  msgpack::sbuffer buf;
  msgpack::packer<msgpack::sbuffer> pk{&buf};
  Mp& key(const std::string& k) {
    pk.pack(k);
    return *this;
  }
  Mp& bin(const std::string& bytes) {
    pk.pack_bin(static_cast<std::uint32_t>(bytes.size()));
    pk.pack_bin_body(bytes.data(), static_cast<std::uint32_t>(bytes.size()));
    return *this;
  }
  std::string str() const { return std::string(buf.data(), buf.size()); }
};

template <class T>
std::string raw(const std::vector<T>& v) {
  return std::string(reinterpret_cast<const char*>(v.data()), v.size() * sizeof(T));
}

std::string header_bytes(MsgType type, StreamId stream = 7, std::uint64_t seq = 3,
                         std::uint16_t version = kSchemaVersion) {
  Header h;
  h.type = static_cast<std::uint16_t>(type);
  h.version = version;
  h.stream = stream;
  h.seq = seq;
  return encode_header(h);
}

// Calls decode and returns the DecodeError message; fails the test if decoding succeeds or throws
// anything else.
std::string decode_error(std::string_view header, std::string_view payload,
                         std::size_t max_bytes = kDefaultMaxMessageBytes) {
  try {
    decode(header, payload, max_bytes);
  } catch (const DecodeError& e) {
    EXPECT_STRNE(e.what(), "");
    return e.what();
  } catch (const std::exception& e) {
    ADD_FAILURE() << "threw a non-DecodeError: " << e.what();
    return {};
  }
  ADD_FAILURE() << "decoded without an error";
  return {};
}

// Decoding either succeeds or throws DecodeError with a message; anything else is a failure.
// Returns true if it decoded.
bool decodes_or_decode_error(std::string_view header, std::string_view payload, const std::string& what) {
  try {
    decode(header, payload);
    return true;
  } catch (const DecodeError& e) {
    if (std::string(e.what()).empty()) ADD_FAILURE() << what << ": DecodeError without a message";
  } catch (const std::exception& e) {
    ADD_FAILURE() << what << ": threw a non-DecodeError: " << e.what();
  } catch (...) {
    ADD_FAILURE() << what << ": threw a non-exception";
  }
  return false;
}

// ================================================================== round trips

// Every payload type survives encode -> decode, and the header fields come back unchanged.
TEST(CodecRoundTrip, EveryPayloadTypeAndHeader) {
  auto payloads = canonical_payloads();
  ASSERT_EQ(payloads.size(), std::variant_size_v<Payload>);
  for (const auto& p : payloads) {
    SCOPED_TRACE(type_name(p));
    Envelope in = envelope_of(p, canonical_header(p));
    EncodedEnvelope enc = encode(in);
    Envelope out = decode(enc.header, enc.payload);
    EXPECT_EQ(out.header, in.header);
    ASSERT_TRUE(out.payload);
    EXPECT_TRUE(same_payload(*out.payload, p));
    EXPECT_EQ(out.type(), type_of(p));
  }
}

// encode() derives type and version from the payload, whatever the envelope's header says.
TEST(CodecRoundTrip, EncodeStampsTypeAndVersion) {
  Envelope in = envelope_of(error_report(), Header{});
  in.header.type = 3;  // wrong on purpose
  in.header.version = 9;
  in.header.stream = 11;
  Envelope out = decode(encode(in).header, encode(in).payload);
  EXPECT_EQ(out.header.type, static_cast<std::uint16_t>(MsgType::kError));
  EXPECT_EQ(out.header.version, kSchemaVersion);
  EXPECT_EQ(out.header.stream, 11u);
  ASSERT_NE(out.get<ErrorReport>(), nullptr);
  EXPECT_EQ(*out.get<ErrorReport>(), error_report());
}

TEST(CodecRoundTrip, EncodeWithoutPayloadThrows) {
  Envelope e;
  EXPECT_THROW(encode(e), std::invalid_argument);
}

// Header extremes: full 64-bit stream/seq, INT64_MIN/MAX times, all flag bits.
TEST(CodecRoundTrip, HeaderExtremes) {
  Header h;
  h.type = static_cast<std::uint16_t>(MsgType::kPose);
  h.version = 1;
  h.stream = std::numeric_limits<std::uint64_t>::max();
  h.seq = std::numeric_limits<std::uint64_t>::max() - 1;
  h.t_capture = kNoTime;
  h.t_emit = std::numeric_limits<std::int64_t>::max();
  h.flags = 0xffffffffu;
  EXPECT_EQ(decode_header(encode_header(h)), h);
  h.t_capture = 0;
  h.t_emit = -1;
  h.flags = 0;
  h.stream = 0;
  h.seq = 0;
  EXPECT_EQ(decode_header(encode_header(h)), h);
}

// Empty batches and a body-less Sequence (no joints column content) round trip as well.
TEST(CodecRoundTrip, EmptyBatchesAndSequenceWithoutJoints) {
  Sequence s = sequence();
  s.joints.clear();
  s.n_frames = 0;
  std::vector<Payload> payloads = {ObjectInfoBatch{},  PoseBatch{},  GazeSampleBatch{}, GazeRayBatch{},
                                   ObjectStateBatch{}, BodyBatch{},  HandBatch{},       EventBatch{},
                                   EndOfStream{},      StreamInfo{}, ErrorReport{},     s};
  for (const auto& p : payloads) {
    SCOPED_TRACE(type_name(p));
    Envelope out = decode(encode_header(canonical_header(p)), encode_payload(p));
    ASSERT_TRUE(out.payload);
    EXPECT_TRUE(same_payload(*out.payload, p));
  }
}

// The per-frame gaze column is optional: present, it round trips (NaN marks frames without gaze).
TEST(CodecRoundTrip, SequenceWithGaze) {
  Sequence s = sequence();
  s.gaze.assign(static_cast<std::size_t>(s.n_frames) * 3, 0.25);
  s.gaze[1] = std::numeric_limits<double>::quiet_NaN();
  Envelope out = decode(encode_header(canonical_header(Payload{s})), encode_payload(Payload{s}));
  const auto& g = out.get<Sequence>()->gaze;
  ASSERT_EQ(g.size(), s.gaze.size());
  EXPECT_TRUE(std::isnan(g[1]));
  EXPECT_EQ(g[0], 0.25);
  EXPECT_EQ(g.back(), 0.25);
}

// Special doubles travel bit-exactly in columns and in arrays: -0.0, infinities, denormals.
TEST(CodecRoundTrip, SpecialDoubles) {
  const double inf = std::numeric_limits<double>::infinity();
  const double denorm = std::numeric_limits<double>::denorm_min();
  GazeRayBatch b;
  b.samples.push_back({0, Vec3(-0.0, inf, -inf), Vec3(denorm, -denorm, 1e308), -0.0});
  Envelope out = decode(encode_header(canonical_header(b)), encode_payload(b));
  const auto& r = out.get<GazeRayBatch>()->samples.at(0);
  EXPECT_TRUE(std::signbit(r.origin.x()));
  EXPECT_EQ(r.origin.y(), inf);
  EXPECT_EQ(r.origin.z(), -inf);
  EXPECT_EQ(r.dir.x(), denorm);
  EXPECT_TRUE(std::signbit(r.depth_m));

  // Scalar doubles (map fields, Vec3/Pose arrays) go through msgpack's pack_double, which writes
  // integral values as msgpack integers: the decoder must accept those as numbers. (-0.0 therefore
  // comes back as +0.0 in these fields; it compares equal, so == round trips still hold.)
  Prime p = prime();
  p.delta_m = 3.0;
  p.event.target = Target::box(Vec3(-inf, -2.0, 1e18), Vec3(inf, 1, 4.5));
  Envelope po = decode(encode_header(canonical_header(p)), encode_payload(p));
  EXPECT_EQ(po.get<Prime>()->delta_m, 3.0);
  EXPECT_EQ(po.get<Prime>()->event.target.min, Vec3(-inf, -2.0, 1e18));
  EXPECT_EQ(po.get<Prime>()->event.target.max, Vec3(inf, 1, 4.5));
  p.delta_m = -0.0;
  EXPECT_EQ(decode(encode_header(canonical_header(p)), encode_payload(p)).get<Prime>()->delta_m, 0.0);
}

// Regression (was a bug, now fixed): decode_body(kEndOfStream) looks each counter up again by k.c_str(), so a counter name with an
// embedded NUL byte is truncated at the NUL and its value silently becomes 0 (codec.cpp, the
// kEndOfStream case: `e.counters[k] = cm.i64(k.c_str())`). msgpack strings are length-delimited and
// every other string field round-trips such names; the counter should come back with its value.
TEST(CodecRoundTrip, CounterNameWithNulByte) {
  EndOfStream e;
  e.counters[std::string("a\0b", 3)] = 5;
  Envelope out = decode(encode_header(canonical_header(e)), encode_payload(e));
  ASSERT_NE(out.get<EndOfStream>(), nullptr);
  EXPECT_EQ(out.get<EndOfStream>()->counters, e.counters);
}

// ================================================================== golden files

std::string golden_dir() { return std::string(PR_TESTDATA_DIR) + "/golden_v1"; }

bool write_golden() {
  const char* v = std::getenv("PR_WRITE_GOLDEN");
  return v && std::string(v) == "1";
}

// Schema v1 bytes are pinned: today's encoder writes exactly the stored bytes, and the stored bytes
// decode to the canonical values (so data written by older builds stays readable).
TEST(Golden, SchemaV1Bytes) {
  if (write_golden()) fs::create_directories(golden_dir());
  for (const auto& p : canonical_payloads()) {
    const std::string name = type_name(p);
    SCOPED_TRACE(name);
    const std::string hpath = golden_dir() + "/" + name + ".header.bin";
    const std::string ppath = golden_dir() + "/" + name + ".payload.bin";
    EncodedEnvelope enc = encode(envelope_of(p, canonical_header(p)));
    if (write_golden()) {
      test::write_text(hpath, enc.header);
      test::write_text(ppath, enc.payload);
    }
    ASSERT_TRUE(fs::exists(hpath)) << hpath << " is missing (generate with PR_WRITE_GOLDEN=1)";
    ASSERT_TRUE(fs::exists(ppath)) << ppath << " is missing (generate with PR_WRITE_GOLDEN=1)";
    const std::string gh = test::read_text(hpath), gp = test::read_text(ppath);
    Envelope out = decode(gh, gp);
    EXPECT_EQ(out.header, canonical_header(p));
    ASSERT_TRUE(out.payload);
    EXPECT_TRUE(same_payload(*out.payload, p));
    EXPECT_EQ(enc.header, gh) << "header encoding changed";
    EXPECT_EQ(enc.payload, gp) << "payload encoding changed";
  }
}

// Every golden file in the folder belongs to a known type (no stale leftovers from renamed types).
TEST(Golden, NoStrayFiles) {
  std::set<std::string> expected;
  for (const auto& p : canonical_payloads()) {
    expected.insert(type_name(p) + ".header.bin");
    expected.insert(type_name(p) + ".payload.bin");
  }
  ASSERT_TRUE(fs::is_directory(golden_dir()));
  std::set<std::string> found;
  for (const auto& f : fs::directory_iterator(golden_dir())) found.insert(f.path().filename().string());
  EXPECT_EQ(found, expected);
}

// ================================================================== hostile input

TEST(CodecHostile, EmptyFrames) {
  const std::string h = header_bytes(MsgType::kPose, 5, 9);
  EXPECT_THROW(decode_header(""), DecodeError);
  std::string msg = decode_error("", encode_payload(pose_batch()));
  EXPECT_NE(msg.find("header"), std::string::npos) << msg;
  msg = decode_error(h, "");
  EXPECT_NE(msg.find("stream 5 seq 9"), std::string::npos) << msg;
  EXPECT_NE(msg.find("empty"), std::string::npos) << msg;
  decode_error("", "");
}

// Every proper prefix of a valid header and of every valid payload is rejected.
TEST(CodecHostile, EveryTruncation) {
  for (const auto& p : canonical_payloads()) {
    SCOPED_TRACE(type_name(p));
    EncodedEnvelope enc = encode(envelope_of(p, canonical_header(p)));
    for (std::size_t n = 0; n < enc.header.size(); ++n) {
      try {
        decode_header(std::string_view(enc.header).substr(0, n));
        ADD_FAILURE() << "header prefix of " << n << " bytes decoded";
      } catch (const DecodeError& e) {
        EXPECT_STRNE(e.what(), "");
      }
    }
    const std::string where =
        fmt::format("stream {} seq {}", canonical_header(p).stream, canonical_header(p).seq);
    for (std::size_t n = 0; n < enc.payload.size(); ++n) {
      std::string msg = decode_error(enc.header, std::string_view(enc.payload).substr(0, n));
      EXPECT_NE(msg.find(where), std::string::npos) << "prefix " << n << ": " << msg;
      if (::testing::Test::HasFailure()) return;  // one broken case is enough output
    }
  }
}

TEST(CodecHostile, TrailingBytes) {
  const std::string h = header_bytes(MsgType::kError, 2, 4);
  const std::string p = encode_payload(error_report());
  ASSERT_NO_THROW(decode(h, p));
  EXPECT_THROW(decode_header(h + '\xc0'), DecodeError);
  std::string msg = decode_error(h, p + '\x00');
  EXPECT_NE(msg.find("trailing"), std::string::npos) << msg;
  EXPECT_NE(msg.find("stream 2 seq 4"), std::string::npos) << msg;
  msg = decode_error(h, p + p);
  EXPECT_NE(msg.find("trailing"), std::string::npos) << msg;
}

// Seeded random frames: as header, as payload behind a valid header of each type, and both at once.
TEST(CodecHostile, RandomBytes) {
  std::mt19937 rng(20240611);
  auto random_bytes = [&](std::size_t max_len) {
    std::string s(std::uniform_int_distribution<std::size_t>(0, max_len)(rng), '\0');
    for (auto& c : s) c = static_cast<char>(rng() & 0xff);
    return s;
  };
  const std::vector<MsgType> types = {MsgType::kStreamInfo,  MsgType::kObjectInfo, MsgType::kPose,
                                      MsgType::kGazeSample,  MsgType::kGazeRay,    MsgType::kObjectState,
                                      MsgType::kBody,        MsgType::kHand,       MsgType::kEvent,
                                      MsgType::kPrime,       MsgType::kDiscard,    MsgType::kSequence,
                                      MsgType::kEndOfStream, MsgType::kError};
  for (int i = 0; i < 4000; ++i) {
    std::string p = random_bytes(96);
    decodes_or_decode_error(header_bytes(types[i % types.size()]), p, fmt::format("case {} payload", i));
    decodes_or_decode_error(random_bytes(24), p, fmt::format("case {} both", i));
    // A valid map prefix makes the random tail reach the field decoders rather than fail at the top.
    std::string mp = std::string(1, static_cast<char>(0x80 | (rng() % 8))) + random_bytes(64);
    decodes_or_decode_error(header_bytes(types[(i / 3) % types.size()]), mp, fmt::format("case {} map", i));
    if (::testing::Test::HasFailure()) return;
  }
}

// Each byte of each valid encoding replaced by a few values: decodes or DecodeError, nothing else.
TEST(CodecHostile, SingleByteMutations) {
  int decoded = 0, rejected = 0;
  for (const auto& p : canonical_payloads()) {
    SCOPED_TRACE(type_name(p));
    EncodedEnvelope enc = encode(envelope_of(p, canonical_header(p)));
    for (std::size_t i = 0; i < enc.payload.size(); ++i) {
      const auto orig = static_cast<unsigned char>(enc.payload[i]);
      for (unsigned v : {0x00u, 0xffu, orig ^ 0x01u, orig ^ 0x80u, 0xc1u, 0xdfu, orig + 1u}) {
        std::string m = enc.payload;
        m[i] = static_cast<char>(v);
        (decodes_or_decode_error(enc.header, m, fmt::format("payload byte {} = {:#x}", i, v)) ? decoded
                                                                                              : rejected)++;
      }
      if (::testing::Test::HasFailure()) return;
    }
    for (std::size_t i = 0; i < enc.header.size(); ++i) {
      for (unsigned v : {0x00u, 0xffu, 0x02u, 0x7fu, 0xc1u}) {
        std::string m = enc.header;
        m[i] = static_cast<char>(v);
        (decodes_or_decode_error(m, enc.payload, fmt::format("header byte {} = {:#x}", i, v)) ? decoded
                                                                                              : rejected)++;
      }
    }
  }
  // Both outcomes occur: the test really exercised the decoder, not only the framing.
  EXPECT_GT(decoded, 0);
  EXPECT_GT(rejected, 0);
}

// A batch whose "n" claims more samples than its bytes hold is rejected before any big allocation.
TEST(CodecHostile, SampleCountBeyondBytes) {
  const std::string h = header_bytes(MsgType::kGazeSample, 1, 2);
  for (std::uint64_t n :
       {std::uint64_t{1} << 20, std::uint64_t{1} << 40, std::numeric_limits<std::uint64_t>::max()}) {
    Mp m;
    m.pk.pack_map(4);
    m.key("n").pk.pack_uint64(n);
    m.key("t").bin(raw(std::vector<std::int64_t>{1, 2}));
    m.key("dir").bin(raw(std::vector<double>(6, 0.5)));
    m.key("depth").bin(raw(std::vector<double>{1, 2}));
    std::string msg = decode_error(h, m.str());
    EXPECT_NE(msg.find("stream 1 seq 2"), std::string::npos) << msg;
    EXPECT_NE(msg.find("sample count"), std::string::npos) << msg;
  }
  // One sample more than the columns hold: caught by the column size check.
  Mp m;
  m.pk.pack_map(4);
  m.key("n").pk.pack_uint64(3);
  m.key("t").bin(raw(std::vector<std::int64_t>{1, 2}));
  m.key("dir").bin(raw(std::vector<double>(6, 0.5)));
  m.key("depth").bin(raw(std::vector<double>{1, 2}));
  std::string msg = decode_error(h, m.str());
  EXPECT_NE(msg.find("gaze_sample.t"), std::string::npos) << msg;

  // Same for a Sequence's joint frame count.
  Mp s;
  s.pk.pack_map(3);
  s.key("event").pk.pack_map(0);
  s.key("n_joint_frames").pk.pack_uint64(1'000'000);
  s.key("joints").bin(raw(std::vector<double>(66, 1.0)));
  msg = decode_error(header_bytes(MsgType::kSequence, 1, 2), s.str());
  EXPECT_NE(msg.find("joint frame count"), std::string::npos) << msg;
}

// A column of the wrong byte size (not a whole number of samples, or too long) is rejected and named.
TEST(CodecHostile, ColumnWithWrongByteSize) {
  const std::string h = header_bytes(MsgType::kPose, 3, 8);
  auto pose = [](const std::string& t, const std::string& pos, const std::string& quat) {
    Mp m;
    m.pk.pack_map(4);
    m.key("n").pk.pack_uint64(2);
    m.key("t").bin(t);
    m.key("pos").bin(pos);
    m.key("quat_wxyz").bin(quat);
    return m.str();
  };
  const std::string t = raw(std::vector<std::int64_t>{1, 2}), pos = raw(std::vector<double>(6, 0.0)),
                    quat = raw(std::vector<double>(8, 0.5));
  ASSERT_NO_THROW(decode(h, pose(t, pos, quat)));
  std::string msg = decode_error(h, pose(t.substr(0, 15), pos, quat));
  EXPECT_NE(msg.find("pose.t"), std::string::npos) << msg;
  EXPECT_NE(msg.find("15 bytes"), std::string::npos) << msg;
  EXPECT_NE(msg.find("stream 3 seq 8"), std::string::npos) << msg;
  msg = decode_error(h, pose(t, pos + std::string(8, '\0'), quat));
  EXPECT_NE(msg.find("pose.pos"), std::string::npos) << msg;
  msg = decode_error(h, pose(t, pos, quat.substr(8)));
  EXPECT_NE(msg.find("pose.quat_wxyz"), std::string::npos) << msg;
  // Hand flags are one byte per sample.
  Mp hm;
  hm.pk.pack_map(2);
  hm.key("n").pk.pack_uint64(0);
  hm.key("flags").bin("x");
  msg = decode_error(header_bytes(MsgType::kHand), hm.str());
  EXPECT_NE(msg.find("hand.flags"), std::string::npos) << msg;
  // A column that is not binary at all.
  Mp wm;
  wm.pk.pack_map(2);
  wm.key("n").pk.pack_uint64(1);
  wm.key("t").pk.pack(std::vector<std::int64_t>{1});
  msg = decode_error(header_bytes(MsgType::kBody), wm.str());
  EXPECT_NE(msg.find("expected binary column"), std::string::npos) << msg;
  // A missing column when n > 0.
  Mp mm;
  mm.pk.pack_map(1);
  mm.key("n").pk.pack_uint64(1);
  msg = decode_error(header_bytes(MsgType::kBody), mm.str());
  EXPECT_NE(msg.find("missing column"), std::string::npos) << msg;
}

TEST(CodecHostile, UnknownMessageType) {
  const std::string p = encode_payload(error_report());
  for (std::uint16_t t : {0, 14, 50, 99, 102, 65535}) {
    Header h;
    h.type = t;
    h.stream = 77;
    h.seq = 5;
    std::string msg = decode_error(encode_header(h), p);
    EXPECT_NE(msg.find("stream 77 seq 5"), std::string::npos) << msg;
    EXPECT_NE(msg.find(fmt::format("unknown message type {}", t)), std::string::npos) << msg;
  }
}

TEST(CodecHostile, SchemaVersionAboveSupported) {
  const std::string p = encode_payload(pose_batch());
  for (std::uint16_t v : {static_cast<std::uint16_t>(kSchemaVersion + 1), std::uint16_t{65535}}) {
    std::string msg = decode_error(header_bytes(MsgType::kPose, 4, 6, v), p);
    EXPECT_NE(msg.find("stream 4 seq 6"), std::string::npos) << msg;
    EXPECT_NE(msg.find(fmt::format("version {}", v)), std::string::npos) << msg;
    EXPECT_NE(msg.find("pose"), std::string::npos) << msg;
  }
  // Version 0 was never written.
  decode_error(header_bytes(MsgType::kPose, 4, 6, 0), p);
}

TEST(CodecHostile, PayloadAboveMaxBytes) {
  const std::string h = header_bytes(MsgType::kBody, 9, 1);
  const std::string p = encode_payload(body_batch());
  ASSERT_NO_THROW(decode(h, p, p.size()));  // exactly at the limit is fine
  std::string msg = decode_error(h, p, p.size() - 1);
  EXPECT_NE(msg.find("stream 9 seq 1"), std::string::npos) << msg;
  EXPECT_NE(msg.find("limit"), std::string::npos) << msg;
  decode_error(h, p, 16);
  // Headers have their own fixed bound (1 KiB).
  Mp big;
  big.pk.pack_array(8);
  for (int i = 0; i < 7; ++i) big.pk.pack_uint8(1);
  big.pk.pack(std::string(2000, 'x'));
  EXPECT_THROW(decode_header(big.str()), DecodeError);
}

TEST(CodecHostile, MapKeyNotAString) {
  // Top level.
  Mp m;
  m.pk.pack_map(2);
  m.key("node").pk.pack("x");
  m.pk.pack_uint8(1);
  m.pk.pack("value");
  std::string msg = decode_error(header_bytes(MsgType::kError, 6, 6), m.str());
  EXPECT_NE(msg.find("map key is not a string"), std::string::npos) << msg;
  EXPECT_NE(msg.find("stream 6 seq 6"), std::string::npos) << msg;
  // Binary key (same bytes as a string, different type).
  Mp b;
  b.pk.pack_map(1);
  b.bin("node");
  b.pk.pack("x");
  msg = decode_error(header_bytes(MsgType::kError), b.str());
  EXPECT_NE(msg.find("map key is not a string"), std::string::npos) << msg;
  // Nested: an event's target map and the end-of-stream counters.
  Mp e;
  e.pk.pack_map(1);
  e.key("events").pk.pack_array(1);
  e.pk.pack_map(1);
  e.key("target").pk.pack_map(1);
  e.pk.pack_nil();
  e.pk.pack(true);
  msg = decode_error(header_bytes(MsgType::kEvent), e.str());
  EXPECT_NE(msg.find("event.events[0].target"), std::string::npos) << msg;
  Mp c;
  c.pk.pack_map(1);
  c.key("counters").pk.pack_map(1);
  c.pk.pack_int64(-3);
  c.pk.pack_int64(4);
  msg = decode_error(header_bytes(MsgType::kEndOfStream), c.str());
  EXPECT_NE(msg.find("counters"), std::string::npos) << msg;
}

// Fields of the wrong msgpack type are rejected with the field's path in the message.
TEST(CodecHostile, WrongFieldTypes) {
  struct Case {
    MsgType type;
    std::function<void(Mp&)> build;
    const char* expect;
  };
  std::vector<Case> cases = {
      {MsgType::kStreamInfo,
       [](Mp& m) {
         m.pk.pack_map(1);
         m.key("dataset").pk.pack_uint8(5);
       },
       "stream_info.dataset"},
      {MsgType::kStreamInfo,
       [](Mp& m) {
         m.pk.pack_map(1);
         m.key("has_pose").pk.pack("yes");
       },
       "expected bool"},
      {MsgType::kStreamInfo,
       [](Mp& m) {
         m.pk.pack_map(1);
         m.key("world_up").pk.pack("x");
       },
       "world_up"},
      {MsgType::kStreamInfo,
       [](Mp& m) {
         m.pk.pack_map(1);
         m.key("world_up").pk.pack("");
       },
       "world_up"},
      {MsgType::kStreamInfo,
       [](Mp& m) {
         m.pk.pack_map(1);
         m.key("device_T_gaze").pk.pack(std::vector<double>(6, 0.0));
       },
       "device_T_gaze"},
      {MsgType::kStreamInfo,
       [](Mp& m) {
         m.pk.pack_map(1);
         m.key("device_T_gaze").pk.pack(std::vector<std::string>(7, "a"));
       },
       "device_T_gaze"},
      {MsgType::kPose,
       [](Mp& m) {
         m.pk.pack_map(1);
         m.key("n").pk.pack_int64(-1);
       },
       "expected unsigned integer"},
      {MsgType::kPose,
       [](Mp& m) {
         m.pk.pack_map(1);
         m.key("n").pk.pack_double(2.5);
       },
       "pose.n"},
      {MsgType::kObjectInfo,
       [](Mp& m) {
         m.pk.pack_map(1);
         m.key("objects").pk.pack_map(0);
       },
       "objects"},
      {MsgType::kObjectInfo, [](Mp& m) { m.pk.pack_map(0); }, "missing field 'objects'"},
      {MsgType::kObjectInfo,
       [](Mp& m) {
         m.pk.pack_map(1);
         m.key("objects").pk.pack_array(1);
         m.pk.pack_uint8(3);
       },
       "objects[0]"},
      {MsgType::kObjectInfo,
       [](Mp& m) {
         m.pk.pack_map(1);
         m.key("objects").pk.pack_array(1);
         m.pk.pack_map(1);
         m.key("box_min").pk.pack(std::vector<double>{1, 2});
       },
       "box_min"},
      {MsgType::kEvent,
       [](Mp& m) {
         m.pk.pack_map(1);
         m.key("events").pk.pack("none");
       },
       "events"},
      {MsgType::kEvent,
       [](Mp& m) {
         m.pk.pack_map(1);
         m.key("events").pk.pack_array(1);
         m.pk.pack_map(1);
         m.key("t_event").pk.pack_double(1.5);
       },
       "t_event"},
      {MsgType::kEvent,
       [](Mp& m) {
         m.pk.pack_map(1);
         m.key("events").pk.pack_array(1);
         m.pk.pack_map(1);
         m.key("action").pk.pack("jump");
       },
       "unknown action 'jump'"},
      {MsgType::kEvent,
       [](Mp& m) {
         m.pk.pack_map(1);
         m.key("events").pk.pack_array(1);
         m.pk.pack_map(1);
         m.key("t_event").pk.pack_uint64(std::uint64_t{1} << 63);
       },
       "out of range"},
      {MsgType::kPrime,
       [](Mp& m) {
         m.pk.pack_map(1);
         m.key("t_prime").pk.pack(0);
       },
       "missing field 'event'"},
      {MsgType::kPrime,
       [](Mp& m) {
         m.pk.pack_map(2);
         m.key("event").pk.pack_map(0);
         m.key("delta_m").pk.pack("far");
       },
       "prime.delta_m"},
      {MsgType::kDiscard,
       [](Mp& m) {
         m.pk.pack_map(1);
         m.key("event").pk.pack_array(0);
       },
       "expected a map"},
      {MsgType::kSequence,
       [](Mp& m) {
         m.pk.pack_map(2);
         m.key("event").pk.pack_map(0);
         m.key("text").pk.pack_nil();
       },
       "sequence.text"},
      {MsgType::kEndOfStream,
       [](Mp& m) {
         m.pk.pack_map(1);
         m.key("counters").pk.pack_array(0);
       },
       "counters"},
      {MsgType::kEndOfStream,
       [](Mp& m) {
         m.pk.pack_map(1);
         m.key("counters").pk.pack_map(1);
         m.key("x").pk.pack(0.5);
       },
       "counters.x"},
      {MsgType::kError,
       [](Mp& m) {
         m.pk.pack_map(1);
         m.key("fatal").pk.pack_uint8(1);
       },
       "error.fatal"},
      {MsgType::kError,
       [](Mp& m) {
         m.pk.pack_array(4);
         for (int i = 0; i < 4; ++i) m.pk.pack("s");
       },
       "expected a map"},
      {MsgType::kGazeRay, [](Mp& m) { m.pk.pack("not a map"); }, "expected a map"},
  };
  for (std::size_t i = 0; i < cases.size(); ++i) {
    SCOPED_TRACE(fmt::format("case {} ({})", i, cases[i].expect));
    Mp m;
    cases[i].build(m);
    std::string msg = decode_error(header_bytes(cases[i].type, 12, 34), m.str());
    EXPECT_NE(msg.find(cases[i].expect), std::string::npos) << msg;
    EXPECT_NE(msg.find("stream 12 seq 34"), std::string::npos) << msg;
  }
}

// msgpack allocates an array's elements when it reads the count: a 5-byte header claiming
// 524,288 elements (under the old flat limit of 2^20) allocated 8 MB before failing. No count may
// exceed the bytes there are (the live protocol's 64 GiB case, found by fuzzing, was the same).
TEST(CodecHostile, ACountLargerThanTheBytesIsRefusedBeforeAnyAllocation) {
  for (const std::string& bytes : {std::string("\xdd\x00\x08\x00\x00", 5), std::string("\xdf\x00\x00\x10\x00", 5)}) {
    try {
      decode_header(bytes);
      ADD_FAILURE() << "decoded";
    } catch (const DecodeError& e) {
      EXPECT_NE(std::string(e.what()).find("size overflow"), std::string::npos) << e.what();
    }
  }
}

// Header fields of the wrong type or range; these fail before stream/seq are known.
TEST(CodecHostile, BadHeaders) {
  auto hdr = [](const std::function<void(Mp&)>& f) {
    Mp m;
    f(m);
    return m.str();
  };
  const std::vector<std::string> bad = {
      hdr([](Mp& m) { m.pk.pack_map(0); }),
      hdr([](Mp& m) {
        m.pk.pack_array(3);
        for (int i = 0; i < 3; ++i) m.pk.pack_uint8(1);
      }),
      hdr([](Mp& m) {
        m.pk.pack_array(4);
        m.pk.pack_uint32(70000);
        for (int i = 0; i < 3; ++i) m.pk.pack_uint8(1);
      }),
      hdr([](Mp& m) {
        m.pk.pack_array(4);
        m.pk.pack_int8(-1);
        for (int i = 0; i < 3; ++i) m.pk.pack_uint8(1);
      }),
      hdr([](Mp& m) {
        m.pk.pack_array(4);
        m.pk.pack_uint8(1);
        m.pk.pack_uint8(1);
        m.pk.pack("s");
        m.pk.pack_uint8(1);
      }),
      hdr([](Mp& m) {
        m.pk.pack_array(5);
        for (int i = 0; i < 4; ++i) m.pk.pack_uint8(1);
        m.pk.pack_double(1.5);
      }),
      hdr([](Mp& m) {
        m.pk.pack_array(5);
        for (int i = 0; i < 4; ++i) m.pk.pack_uint8(1);
        m.pk.pack_uint64(std::uint64_t{1} << 63);  // t_capture beyond int64
      }),
      hdr([](Mp& m) {
        m.pk.pack_array(7);
        for (int i = 0; i < 6; ++i) m.pk.pack_uint8(1);
        m.pk.pack_uint64(1ull << 32);
      }),
      hdr([](Mp& m) { m.pk.pack_uint8(1); }),
  };
  for (std::size_t i = 0; i < bad.size(); ++i) {
    SCOPED_TRACE(i);
    try {
      decode_header(bad[i]);
      ADD_FAILURE() << "decoded";
    } catch (const DecodeError& e) {
      EXPECT_NE(std::string(e.what()).find("header"), std::string::npos) << e.what();
    }
    decode_error(bad[i], encode_payload(error_report()));
  }
}

// ================================================================== forward compatibility

// A newer writer's extra keys are ignored, at the top level and inside nested maps.
TEST(CodecForward, UnknownPayloadKeysAreIgnored) {
  Mp m;
  m.pk.pack_map(6);
  m.key("node").pk.pack("adt_reader");
  m.key("future_list").pk.pack(std::vector<int>{1, 2, 3});
  m.key("where").pk.pack("a.csv:3");
  m.key("future_map").pk.pack_map(1);
  m.key("deep").pk.pack_nil();
  m.key("message").pk.pack("bad row");
  m.key("fatal").pk.pack(false);
  Envelope out = decode(header_bytes(MsgType::kError), m.str());
  EXPECT_EQ(*out.get<ErrorReport>(), (ErrorReport{"adt_reader", "a.csv:3", "bad row", false}));

  // A batch with an extra column, and an event with an extra field.
  PoseBatch pb = pose_batch();
  std::vector<std::int64_t> t;
  std::vector<double> pos, quat;
  for (const auto& s : pb.samples) {
    t.push_back(s.t);
    pos.insert(pos.end(), {s.world_T_device.t.x(), s.world_T_device.t.y(), s.world_T_device.t.z()});
    quat.insert(quat.end(), {s.world_T_device.q.w(), s.world_T_device.q.x(), s.world_T_device.q.y(),
                             s.world_T_device.q.z()});
  }
  Mp p;
  p.pk.pack_map(5);
  p.key("velocity").bin(std::string(5, '\x01'));
  p.key("n").pk.pack_uint64(pb.samples.size());
  p.key("t").bin(raw(t));
  p.key("pos").bin(raw(pos));
  p.key("quat_wxyz").bin(raw(quat));
  EXPECT_EQ(*decode(header_bytes(MsgType::kPose), p.str()).get<PoseBatch>(), pb);

  Mp e;
  e.pk.pack_map(2);
  e.key("events").pk.pack_array(1);
  e.pk.pack_map(3);
  e.key("t_event").pk.pack_int64(5);
  e.key("confidence").pk.pack_double(0.9);
  e.key("object").pk.pack("cup");
  e.key("schema_note").pk.pack("v2");
  Event want;
  want.t_event = 5;
  want.object = "cup";
  EXPECT_EQ(*decode(header_bytes(MsgType::kEvent), e.str()).get<EventBatch>(), EventBatch{{want}});
}

// Header arrays are append-only: extra trailing fields from a newer writer are ignored, and an older
// writer's 4-field header reads with zero for the missing fields.
TEST(CodecForward, HeaderLengths) {
  Mp m;
  m.pk.pack_array(10);
  m.pk.pack_uint16(static_cast<std::uint16_t>(MsgType::kError));
  m.pk.pack_uint16(1);
  m.pk.pack_uint64(5);
  m.pk.pack_uint64(6);
  m.pk.pack_int64(-7);
  m.pk.pack_int64(8);
  m.pk.pack_uint32(kFlagReplay);
  m.pk.pack("future");
  m.pk.pack_uint64(123);
  m.pk.pack_map(0);
  Header want{static_cast<std::uint16_t>(MsgType::kError), 1, 5, 6, -7, 8, kFlagReplay};
  EXPECT_EQ(decode_header(m.str()), want);
  Envelope out = decode(m.str(), encode_payload(error_report()));
  EXPECT_EQ(out.header, want);
  EXPECT_EQ(*out.get<ErrorReport>(), error_report());

  Mp old;
  old.pk.pack_array(4);
  old.pk.pack_uint16(static_cast<std::uint16_t>(MsgType::kPose));
  old.pk.pack_uint16(1);
  old.pk.pack_uint64(5);
  old.pk.pack_uint64(6);
  EXPECT_EQ(decode_header(old.str()), (Header{static_cast<std::uint16_t>(MsgType::kPose), 1, 5, 6, 0, 0, 0}));
}

// Older writers omit optional fields: they decode to the struct defaults.
TEST(CodecForward, MissingOptionalFieldsTakeDefaults) {
  Mp m;
  m.pk.pack_map(2);
  m.key("dataset").pk.pack("adt");
  m.key("has_body").pk.pack(true);
  StreamInfo want;
  want.dataset = "adt";
  want.has_body = true;
  const StreamInfo got = *decode(header_bytes(MsgType::kStreamInfo), m.str()).get<StreamInfo>();
  EXPECT_EQ(got, want);
  EXPECT_EQ(got.world_up, 'y');
  EXPECT_EQ(got.device_T_gaze, Pose{});

  Mp empty;
  empty.pk.pack_map(0);
  EXPECT_EQ(*decode(header_bytes(MsgType::kStreamInfo), empty.str()).get<StreamInfo>(), StreamInfo{});

  // An event without times or flags: kNoTime windows, has_location true, action pick.
  Mp e;
  e.pk.pack_map(1);
  e.key("event").pk.pack_map(1);
  e.key("object").pk.pack("box");
  const Prime p = *decode(header_bytes(MsgType::kPrime), e.str()).get<Prime>();
  EXPECT_EQ(p.event.window_start, kNoTime);
  EXPECT_EQ(p.event.annotated_prime, kNoTime);
  EXPECT_TRUE(p.event.has_location);
  EXPECT_EQ(p.event.action, Action::kPick);
  EXPECT_EQ(p.event.object, "box");
  EXPECT_EQ(p.event.target, Target{});
  EXPECT_EQ(p.kind, "");
  EXPECT_EQ(p.delta_m, 0.0);
}

}  // namespace codec_test
}  // namespace pr
