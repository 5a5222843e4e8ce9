// The live protocol codec (nodes/live/protocol.hpp): every message type survives encode → decode,
// and every malformed kind of the spec is recognised as that kind.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <msgpack.hpp>

#include "nodes/live/protocol.hpp"

namespace pr::live {
namespace live_protocol_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

using Packer = msgpack::packer<msgpack::sbuffer>;

Pose pose(double angle, const Vec3& t) { return {t, Quat(Eigen::AngleAxisd(angle, Vec3(0.3, 1, 0.2).normalized()))}; }

Message roundtrip(const Message& m) { return decode(encode(m)); }

TEST(LiveProtocol, EveryTypeRoundTrips) {
  Hello h;
  h.dataset = "adt";
  h.device = "aria-gen2";
  h.world_up = 'y';
  h.has_device_T_cpf = true;
  h.device_T_cpf = pose(0.2, {0.01, 0.02, 0.03});
  h.has_list = true;
  h.has = {"pose", "gaze", "objects"};
  auto back = std::get<Hello>(roundtrip({"rec.1", 0, h}).body);
  EXPECT_EQ(back.dataset, "adt");
  EXPECT_EQ(back.world_up, 'y');
  EXPECT_EQ(back.has, h.has);
  EXPECT_LT((back.device_T_cpf.t - h.device_T_cpf.t).norm(), 1e-12);
  EXPECT_LT(back.device_T_cpf.q.angularDistance(h.device_T_cpf.q), 1e-9);

  PoseBatch pb;
  for (int i = 0; i < 3; ++i) pb.samples.push_back({1000 + i, pose(0.1 * i, {1, 2, 3.0 + i})});
  auto m = roundtrip({"s", 5, pb});
  EXPECT_EQ(m.stream, "s");
  EXPECT_EQ(m.seq, 5u);
  const auto& pb2 = std::get<PoseBatch>(m.body);
  ASSERT_EQ(pb2.samples.size(), 3u);
  for (int i = 0; i < 3; ++i) {
    EXPECT_EQ(pb2.samples[i].t, 1000 + i);
    EXPECT_LT((pb2.samples[i].world_T_device.t - pb.samples[i].world_T_device.t).norm(), 1e-12);
    EXPECT_LT(pb2.samples[i].world_T_device.q.angularDistance(pb.samples[i].world_T_device.q), 1e-9);
  }

  GazeSampleBatch gb;
  gb.samples.push_back({7, Vec3(0.1, -0.2, 1).normalized(), 0.8});
  gb.samples.push_back({8, Vec3(0, 0, 1), std::nan("")});
  auto g2 = std::get<GazeSampleBatch>(roundtrip({"s", 1, gb}).body);
  EXPECT_LT((g2.samples[0].dir - gb.samples[0].dir).norm(), 1e-12);
  EXPECT_DOUBLE_EQ(g2.samples[0].depth_m, 0.8);
  EXPECT_TRUE(std::isnan(g2.samples[1].depth_m));

  HandBatch hb;
  HandSample hs;
  hs.t = 9;
  hs.left_valid = true;
  hs.left_wrist = {0.1, 0.2, 0.3};
  hs.left_palm = {0.1, 0.25, 0.35};
  hb.samples.push_back(hs);
  auto h2 = std::get<HandBatch>(roundtrip({"s", 1, hb}).body);
  EXPECT_TRUE(h2.samples[0].in_device_frame);
  EXPECT_TRUE(h2.samples[0].left_valid);
  EXPECT_FALSE(h2.samples[0].right_valid);
  EXPECT_EQ(h2.samples[0].left_palm, hs.left_palm);

  ObjectInfo oi;
  oi.uid = 42;
  oi.name = "cup";
  oi.has_box = true;
  oi.box_min = {-0.05, 0, -0.05};
  oi.box_max = {0.05, 0.1, 0.05};
  auto o2 = std::get<ObjectInfo>(roundtrip({"s", 1, oi}).body);
  EXPECT_EQ(o2.uid, 42u);
  EXPECT_EQ(o2.box_max, oi.box_max);

  ObjectStateBatch ob;
  ob.samples.push_back({10, 42, pose(0.3, {0.5, 0.9, 0.1})});
  auto ob2 = std::get<ObjectStateBatch>(roundtrip({"s", 1, ob}).body);
  EXPECT_EQ(ob2.samples[0].uid, 42u);

  BodyBatch bb;
  BodySample bs;
  bs.t = 11;
  for (int j = 0; j < kBodyJoints; ++j) bs.joints[j] = Vec3(j, 2 * j, -j);
  bb.samples.push_back(bs);
  EXPECT_EQ(std::get<BodyBatch>(roundtrip({"s", 1, bb}).body).samples[0].joints, bs.joints);

  Event e;
  e.t_event = 123456789;
  e.action = Action::kPut;
  e.object = "cup";
  e.key = "press-3";
  e.target = Target::box({0, 0, 0}, {1, 1, 1});
  e.window_start = 100;
  auto e2 = std::get<Event>(roundtrip({"s", 1, e}).body);
  EXPECT_EQ(e2.t_event, e.t_event);
  EXPECT_EQ(e2.action, Action::kPut);
  EXPECT_EQ(e2.key, "press-3");
  EXPECT_EQ(e2.target, e.target);
  EXPECT_EQ(e2.window_start, 100);
  EXPECT_EQ(e2.source, "live");

  EXPECT_TRUE(std::holds_alternative<Bye>(roundtrip({"s", 9, Bye{}}).body));
}

/// A message built key by key, so tests can break it in each way the spec names.
struct Raw {
  msgpack::sbuffer buf;
  Packer pk{buf};
  std::string bytes() const { return std::string(buf.data(), buf.size()); }
  void str(const std::string& s) { pk.pack(s); }
};

std::string kind_of(const std::string& bytes) {
  try {
    decode(bytes);
  } catch (const Malformed& m) {
    return m.kind;
  }
  return "ok";
}

std::string gaze_with(const std::function<void(Packer&)>& columns, int extra_keys, const std::string& stream = "s",
                      int version = 1, const std::string& type = "gaze") {
  Raw r;
  r.pk.pack_map(4 + extra_keys);
  r.str("v"); r.pk.pack(version);
  r.str("stream"); r.str(stream);
  r.str("seq"); r.pk.pack(3);
  r.str("type"); r.str(type);
  columns(r.pk);
  return r.bytes();
}

TEST(LiveProtocol, EachMalformedKindIsRecognised) {
  auto good = [](Packer& pk) {
    pk.pack("t_ns"); pk.pack(std::vector<std::int64_t>{1, 2});
    pk.pack("yaw_rad"); pk.pack(std::vector<double>{0.1, 0.2});
    pk.pack("pitch_rad"); pk.pack(std::vector<double>{0.0, 0.1});
  };
  EXPECT_EQ(kind_of(gaze_with(good, 3)), "ok");
  EXPECT_EQ(kind_of("\xc1 not msgpack"), "not_msgpack");
  {
    Raw r;
    r.pk.pack(std::vector<int>{1, 2});
    EXPECT_EQ(kind_of(r.bytes()), "not_a_map");
  }
  EXPECT_EQ(kind_of(gaze_with([](Packer& pk) {
              pk.pack("t_ns"); pk.pack(std::vector<std::int64_t>{1, 2});
              pk.pack("yaw_rad"); pk.pack(std::vector<double>{0.1, 0.2});
            }, 2)), "missing_key");
  EXPECT_EQ(kind_of(gaze_with([](Packer& pk) {
              pk.pack("t_ns"); pk.pack(std::vector<std::int64_t>{1, 2});
              pk.pack("yaw_rad"); pk.pack("0.1");
              pk.pack("pitch_rad"); pk.pack(std::vector<double>{0.0, 0.1});
            }, 3)), "wrong_type");
  EXPECT_EQ(kind_of(gaze_with([](Packer& pk) {
              pk.pack("t_ns"); pk.pack(std::vector<std::int64_t>{1, 2});
              pk.pack("yaw_rad"); pk.pack(std::vector<double>{0.1});
              pk.pack("pitch_rad"); pk.pack(std::vector<double>{0.0, 0.1});
            }, 3)), "unequal_columns");
  EXPECT_EQ(kind_of(gaze_with([](Packer& pk) {
              pk.pack("t_ns"); pk.pack(std::vector<std::int64_t>{1, 2});
              pk.pack("yaw_rad"); pk.pack(std::vector<double>{0.1, std::nan("")});
              pk.pack("pitch_rad"); pk.pack(std::vector<double>{0.0, 0.1});
            }, 3)), "not_finite");
  EXPECT_EQ(kind_of(gaze_with(good, 3, "s", 1, "gazes")), "unknown_type");
  EXPECT_EQ(kind_of(gaze_with(good, 3, "s", 2)), "bad_version");
  EXPECT_EQ(kind_of(gaze_with(good, 3, "bad stream/id")), "bad_stream");
  EXPECT_EQ(kind_of(gaze_with(good, 3, std::string(129, 'a'))), "bad_stream");
  {
    Hello h;
    h.device = "caf\xc3";  // a UTF-8 sequence cut short: it could not go into JSON
    EXPECT_EQ(kind_of(encode({"s", 0, h})), "bad_value");
    h.device = "caf\xc3\xa9";
    EXPECT_EQ(kind_of(encode({"s", 0, h})), "ok");
  }
  EXPECT_EQ(kind_of(gaze_with([](Packer& pk) {
              pk.pack("t_ns"); pk.pack(std::vector<std::int64_t>{2, 1});  // decreasing
              pk.pack("yaw_rad"); pk.pack(std::vector<double>{0.1, 0.2});
              pk.pack("pitch_rad"); pk.pack(std::vector<double>{0.0, 0.1});
            }, 3)), "bad_value");
  // Unknown keys are ignored (later versions may add keys).
  EXPECT_EQ(kind_of(gaze_with([&](Packer& pk) {
              good(pk);
              pk.pack("future_key"); pk.pack(7);
            }, 4)), "ok");
  // A malformed message still names its stream and seq, for the per-stream counters.
  try {
    decode(gaze_with(good, 3, "s", 2));
    FAIL();
  } catch (const Malformed& m) {
    EXPECT_EQ(m.stream, "s");
    EXPECT_EQ(m.seq, 3);
  }
}

// Found by fuzz/live_protocol_fuzz: an array count of 2^32 − 1 in a 5-byte message made msgpack
// allocate 64 GiB for the elements before reading them (an out-of-memory abort under ASan). Now
// no count may exceed what the message's bytes can hold: refused as not_msgpack, nothing allocated.
TEST(LiveProtocol, ACountLargerThanTheMessageIsRefusedBeforeAnyAllocation) {
  const std::string huge_array("\xdd\xff\xff\xff\xff", 5);
  const std::string huge_map("\xdf\xff\xff\xff\xff", 5);
  for (const auto& bytes : {huge_array, huge_map}) {
    try {
      decode(bytes);
      ADD_FAILURE() << "decoded";
    } catch (const Malformed& m) {
      EXPECT_EQ(m.kind, "not_msgpack");
      EXPECT_NE(std::string(m.what()).find("size overflow"), std::string::npos) << m.what();
    }
  }
  // A message nested in a valid map: the inner column's count is checked too.
  Raw r;
  r.pk.pack_map(1);
  r.str("t_ns");
  std::string bytes = r.bytes() + std::string("\xdd\x00\x10\x00\x00", 5);  // 1 M elements, none there
  EXPECT_EQ(kind_of(bytes), "not_msgpack");
}

TEST(LiveProtocol, PosesMustBeRigid) {
  Raw r;
  r.pk.pack_map(6);
  r.str("v"); r.pk.pack(1);
  r.str("stream"); r.str("s");
  r.str("seq"); r.pk.pack(1);
  r.str("type"); r.str("pose");
  r.str("t_ns"); r.pk.pack(std::vector<std::int64_t>{1});
  r.str("T_world_device");
  r.pk.pack(std::vector<double>{2, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1});  // scaled
  EXPECT_EQ(kind_of(r.bytes()), "bad_value");
}

TEST(LiveProtocol, StreamIds) {
  EXPECT_TRUE(valid_stream_id("aria-gen2_01.session"));
  EXPECT_FALSE(valid_stream_id(""));
  EXPECT_FALSE(valid_stream_id("a b"));
  EXPECT_TRUE(valid_stream_id(std::string(128, 'x')));
  EXPECT_FALSE(valid_stream_id(std::string(129, 'x')));
}

}  // namespace live_protocol_test
}  // namespace pr::live
