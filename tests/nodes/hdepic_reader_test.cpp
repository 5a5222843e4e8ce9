#include "nodes/hdepic_reader.hpp"

#include <fmt/format.h>
#include <gtest/gtest.h>

#include <filesystem>
#include <functional>
#include <map>
#include <set>

#include "nodes/io/csv.hpp"
#include "util/test_util.hpp"

namespace pr {
namespace hdepic_reader_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

using test::read_all;
using test::write_text;

std::vector<Event> events_of(const std::vector<Envelope>& envs) {
  std::vector<Event> out;
  for (const auto* b : test::payloads<EventBatch>(envs))
    out.insert(out.end(), b->events.begin(), b->events.end());
  return out;
}

std::vector<ErrorReport> errors_of(const std::vector<Envelope>& envs) {
  std::vector<ErrorReport> out;
  for (const auto* e : test::payloads<ErrorReport>(envs)) out.push_back(*e);
  return out;
}

const Event& find_event(const std::vector<Event>& evs, const std::string& key, Action a) {
  for (const auto& e : evs)
    if (e.key == key && e.action == a) return e;
  ADD_FAILURE() << "no event " << key << " " << to_string(a);
  static Event none;
  return none;
}

Recording& find_rec(std::vector<Recording>& recs, const std::string& id) {
  for (auto& r : recs)
    if (r.info.recording == id) return r;
  throw std::runtime_error("no recording " + id);
}

bool any_error_mentions(const std::vector<ErrorReport>& errs, const std::string& a,
                        const std::string& b = {}) {
  for (const auto& e : errs) {
    std::string s = e.where + " " + e.message;
    if (s.find(a) != std::string::npos && s.find(b) != std::string::npos) return true;
  }
  return false;
}

Params params(const std::string& path) { return Params({{"path", path}}); }

constexpr TimeNs kF0Ns = 1'000'000'000'000;  // frame0_tracking_timestamp_us = 1e9 µs

// ---------------------------------------------------------------------------------------------
// Real data: assoc_info.json alone (no masks, no MPS, no time mapping).

TEST(HdepicReader, RealAssocInfoCountsEveryTrack) {
  if (!test::has_data()) GTEST_SKIP() << "no bundled data";
  std::string path = test::data_dir() + "/hd-epic/assoc_info.json";
  auto recs = open_hdepic(params(path));
  ASSERT_EQ(recs.size(), 156u);
  std::size_t picks = 0, puts = 0, tracks = 0;
  std::string prev;
  std::vector<Event> first;  // sources are read once: keep the first video's events
  for (auto& rec : recs) {
    EXPECT_LT(prev, rec.info.recording);  // sorted, unique
    prev = rec.info.recording;
    EXPECT_EQ(rec.info.dataset, "hdepic");
    EXPECT_EQ(rec.info.world_up, 'z');
    EXPECT_TRUE(rec.info.has_events);
    EXPECT_FALSE(rec.info.has_gaze);
    EXPECT_FALSE(rec.info.has_pose);
    EXPECT_EQ(rec.info.source, test::data_dir() + "/hd-epic");
    auto envs = read_all(rec);
    EXPECT_TRUE(errors_of(envs).empty()) << rec.info.recording;
    EXPECT_TRUE(test::payloads<PoseBatch>(envs).empty());
    auto evs = events_of(envs);
    if (rec.info.recording == "P01-20240202-110250") first = evs;
    std::map<std::string, std::pair<int, int>> per_track;
    TimeNs last = kNoTime;
    for (const auto& e : evs) {
      EXPECT_FALSE(e.has_location);
      EXPECT_EQ(e.source, "annotation");
      EXPECT_GE(e.t_event, last);
      last = e.t_event;
      auto& c = per_track[e.key];
      (e.action == Action::kPick ? c.first : c.second)++;
      (e.action == Action::kPick ? picks : puts)++;
    }
    for (const auto& [k, c] : per_track) {
      EXPECT_EQ(c.first, 1) << k;
      EXPECT_EQ(c.second, 1) << k;
    }
    tracks += per_track.size();
    for (const auto* b : test::payloads<EventBatch>(envs)) {
      ASSERT_FALSE(b->events.empty());
      EXPECT_LE(b->events.back().t_event - b->events.front().t_event, 1'000'000'000);
    }
  }
  EXPECT_EQ(picks, 19812u);
  EXPECT_EQ(puts, 19812u);
  EXPECT_EQ(tracks, 19812u);

  // Times are MP4 seconds as ns (first association of the first video).
  const Event& pick = find_event(first, "cda310ba521cf018", Action::kPick);
  const Event& put = find_event(first, "cda310ba521cf018", Action::kPut);
  EXPECT_EQ(pick.t_event, s_to_ns(357.533333333333));
  EXPECT_EQ(put.t_event, s_to_ns(389.6));
  EXPECT_EQ(put.window_start, s_to_ns(389.6) - 10'000'000'000);
  EXPECT_EQ(pick.window_start, kNoTime);
  EXPECT_EQ(pick.object, "juicer bowl");
  EXPECT_EQ(pick.object_uid, 0x4870a5041fe72cb4ull);
}

TEST(HdepicReader, RealBundleFolderWorksToo) {
  if (!test::has_data()) GTEST_SKIP() << "no bundled data";
  auto recs = open_hdepic(params(test::data_dir() + "/hd-epic"));
  EXPECT_EQ(recs.size(), 156u);
}

// ---------------------------------------------------------------------------------------------
// Synthetic bundle.

const char* kTrajHeader =
    "graph_uid,tracking_timestamp_us,utc_timestamp_ns,tx_world_device,ty_world_device,tz_world_device,"
    "qx_world_device,qy_world_device,qz_world_device,qw_world_device,device_linear_velocity_x_device,"
    "device_linear_velocity_y_device,device_linear_velocity_z_device,angular_velocity_x_device,"
    "angular_velocity_y_device,angular_velocity_z_device,gravity_x_world,gravity_y_world,gravity_z_world,"
    "quality_score\n";
const char* kGazeHeader =
    "tracking_timestamp_us,yaw_rads_cpf,pitch_rads_cpf,yaw_low_rads_cpf,pitch_low_rads_cpf,yaw_high_rads_cpf,"
    "pitch_high_rads_cpf,depth_m,session_uid\n";

void write_mps(const std::string& dir, std::int64_t t0_us) {
  std::string traj = kTrajHeader, gaze = kGazeHeader;
  for (int k = 0; k < 5; ++k) {
    traj += fmt::format("g,{},0,{},0,1.5,0,0,0,1,0,0,0,0,0,0,0,0,-9.81,1\n", t0_us + k * 1000, 0.1 * k);
    gaze += fmt::format("{},0.1,-0.2,0.05,-0.25,0.15,-0.15,,s1\n", t0_us + k * 100000);
  }
  write_text(dir + "/mps/slam/closed_loop_trajectory.csv", traj);
  write_text(dir + "/mps/eye_gaze/general_eye_gaze.csv", gaze);
}

std::string write_bundle(const std::string& name, bool with_priming = true) {
  std::string root = test::temp_dir(name);
  write_text(root + "/assoc_info.json", R"({
    "VB": {"00000000000000b1": {"name": "cup", "tracks": [
      {"track_id": "tb1", "time_segment": [1.0, 2.0], "masks": []}]}},
    "VA": {
      "00000000000000a1": {"name": "mug", "tracks": [
        {"track_id": "t2", "time_segment": [1.0, 20.0], "masks": ["m1", "m2"]},
        {"track_id": "t1", "time_segment": [3.0, 5.0], "masks": ["m3"]},
        {"track_id": "t0", "time_segment": [4.0, 6.0], "masks": []}]},
      "00000000000000a2": {"name": "plate", "tracks": [
        {"track_id": "t3", "time_segment": [2.0, 2.5], "masks": ["m4", "missing"]},
        {"track_id": "t4", "time_segment": [10.0333333, 12.0], "masks": ["m5", "m6", "m7"]}]}}
  })");
  write_text(root + "/mask_info.json", R"({"VA": {
    "m1": {"frame_number": 31, "3d_location": [1, 2, 3], "bbox": [0, 0, 10, 10], "fixture": "Null"},
    "m2": {"frame_number": 598, "3d_location": [4, 5, 6], "bbox": [0, 0, 10, 10], "fixture": "P01_counter.001"},
    "m3": {"frame_number": 149, "3d_location": [7, 8, 9]},
    "m4": {"frame_number": 61, "3d_location": [0, 0, 1]},
    "m5": {"frame_number": 290, "3d_location": [5, 5, 5]},
    "m6": {"frame_number": 305, "3d_location": [6, 6, 6]},
    "m7": {"frame_number": 362, "3d_location": [7, 7, 7]}}})");
  write_text(root + "/frame_times.json",
             R"({"VA": {"fps": 30.0, "frame0_tracking_timestamp_us": 1000000000}})");
  write_mps(root + "/VA", 1'000'000'000);
  write_mps(root + "/VB", 5'000'000);
  if (with_priming)
    write_text(root + "/eye-gaze-priming/priming_info.json", R"({"VA": {
      "t2": {"start": {"frame": 30, "3d_location": [1, 2, 3],
                       "prime_stats": {"prime_window_start": 0, "frame_primed": 15, "prime_gap": 0.5}},
             "end": {"frame": 600, "prime_stats": {"frame_primed": -1}}},
      "00000000000000a2": {"end": {"frame": 76, "prime_stats": {"frame_primed": -2}}},
      "00000000000000a1": {"start": {"frame": 121, "prime_stats": {"frame_primed": 100}}},
      "zzz": {"start": {"frame": 1, "prime_stats": {"frame_primed": 0}}}}})");
  return root;
}

TEST(HdepicReader, SyntheticBundleMapsTimesTargetsAndWindows) {
  std::string root = write_bundle("hdepic_synth");
  auto recs = open_hdepic(params(root));
  ASSERT_EQ(recs.size(), 2u);
  EXPECT_EQ(recs[0].info.recording, "VA");
  EXPECT_EQ(recs[1].info.recording, "VB");

  auto& va = recs[0];
  EXPECT_TRUE(va.info.has_pose);
  EXPECT_TRUE(va.info.has_gaze);
  EXPECT_EQ(va.info.source, root);
  auto envs = read_all(va);
  EXPECT_FALSE(test::samples<PoseBatch>(envs).empty());
  EXPECT_FALSE(test::samples<GazeSampleBatch>(envs).empty());
  auto evs = events_of(envs);
  ASSERT_EQ(evs.size(), 10u);

  // Device time: frame0 + round(n·1e6/30) µs.
  const Event& p2 = find_event(evs, "t2", Action::kPick);
  const Event& q2 = find_event(evs, "t2", Action::kPut);
  EXPECT_EQ(p2.t_event, kF0Ns + 1'000'000'000);
  EXPECT_EQ(q2.t_event, kF0Ns + 20'000'000'000);
  EXPECT_EQ(q2.window_start, kF0Ns + 10'000'000'000);  // t_e − 10 s
  EXPECT_EQ(p2.window_start, kNoTime);
  EXPECT_TRUE(p2.has_location && q2.has_location);
  EXPECT_EQ(p2.target, Target::point(Vec3(1, 2, 3)));
  EXPECT_EQ(q2.target, Target::point(Vec3(4, 5, 6)));
  EXPECT_EQ(p2.object, "mug");
  EXPECT_EQ(p2.object_uid, 0xa1u);
  EXPECT_EQ(p2.source, "annotation");

  // One mask (frame 149) is nearer the end (frame 150): the put has it, the pick has none.
  const Event& p1 = find_event(evs, "t1", Action::kPick);
  const Event& q1 = find_event(evs, "t1", Action::kPut);
  EXPECT_FALSE(p1.has_location);
  EXPECT_TRUE(q1.has_location);
  EXPECT_EQ(q1.target.center, Vec3(7, 8, 9));
  EXPECT_EQ(q1.window_start, p1.t_event);  // max(t_e − 10, start) = start
  EXPECT_EQ(p1.t_event, kF0Ns + 3'000'000'000);

  EXPECT_FALSE(find_event(evs, "t0", Action::kPick).has_location);
  EXPECT_FALSE(find_event(evs, "t0", Action::kPut).has_location);

  // A missing mask id leaves one mask (frame 61 ~ start frame 60): pick only.
  const Event& p3 = find_event(evs, "t3", Action::kPick);
  const Event& q3 = find_event(evs, "t3", Action::kPut);
  EXPECT_TRUE(p3.has_location);
  EXPECT_EQ(p3.target.center, Vec3(0, 0, 1));
  EXPECT_FALSE(q3.has_location);
  EXPECT_EQ(q3.t_event, kF0Ns + 2'500'000'000);
  EXPECT_NE(va.info.notes.find("1 mask ids not in mask_info.json"), std::string::npos) << va.info.notes;

  // Three masks: nearest frame to each end. 10.0333333 s → frame 301 → 10 033 333 µs.
  const Event& p4 = find_event(evs, "t4", Action::kPick);
  const Event& q4 = find_event(evs, "t4", Action::kPut);
  EXPECT_EQ(p4.t_event, kF0Ns + 10'033'333'000);
  EXPECT_EQ(p4.target.center, Vec3(6, 6, 6));
  EXPECT_EQ(q4.target.center, Vec3(7, 7, 7));

  // Priming: track id match, association id match (by frame), unknown id reported.
  EXPECT_EQ(p2.annotated_prime, kF0Ns + 500'000'000);  // frame 15
  EXPECT_FALSE(p2.annotated_unprimed);
  EXPECT_TRUE(q2.annotated_unprimed);
  EXPECT_EQ(q2.annotated_prime, kNoTime);
  EXPECT_TRUE(q3.annotated_unprimed);  // a2 end frame 76 → t3 (75), not t4 (360)
  EXPECT_FALSE(q4.annotated_unprimed);
  EXPECT_EQ(find_event(evs, "t0", Action::kPick).annotated_prime, kF0Ns + 3'333'333'000);  // frame 100
  EXPECT_EQ(find_event(evs, "t1", Action::kPick).annotated_prime, kNoTime);
  auto errs = errors_of(envs);
  ASSERT_EQ(errs.size(), 1u);
  EXPECT_TRUE(any_error_mentions(errs, "priming_info.json", "zzz"));

  // Batches: events in time order, t_capture = first event, each batch within 1 s.
  TimeNs last = kNoTime;
  for (const auto& e : envs) {
    const auto* b = e.get<EventBatch>();
    if (!b) continue;
    EXPECT_EQ(e.header.t_capture, b->events.front().t_event);
    EXPECT_LE(b->events.back().t_event - b->events.front().t_event, 1'000'000'000);
    for (const auto& ev : b->events) {
      EXPECT_GE(ev.t_event, last);
      last = ev.t_event;
    }
  }

  // VB: MPS present but no time mapping → error, no MPS streams, MP4 seconds.
  auto& vb = recs[1];
  EXPECT_FALSE(vb.info.has_gaze);
  EXPECT_FALSE(vb.info.has_pose);
  auto benvs = read_all(vb);
  EXPECT_TRUE(test::payloads<PoseBatch>(benvs).empty());
  EXPECT_TRUE(test::payloads<GazeSampleBatch>(benvs).empty());
  auto berrs = errors_of(benvs);
  ASSERT_EQ(berrs.size(), 1u);
  EXPECT_TRUE(any_error_mentions(berrs, "VB", "time mapping"));
  // The error comes in the preamble, right after StreamInfo.
  ASSERT_GE(benvs.size(), 2u);
  EXPECT_NE(benvs[1].get<ErrorReport>(), nullptr);
  auto bevs = events_of(benvs);
  ASSERT_EQ(bevs.size(), 2u);
  EXPECT_EQ(find_event(bevs, "tb1", Action::kPick).t_event, 1'000'000'000);
  EXPECT_EQ(find_event(bevs, "tb1", Action::kPut).t_event, 2'000'000'000);
  EXPECT_EQ(find_event(bevs, "tb1", Action::kPut).window_start, 1'000'000'000);
}

TEST(HdepicReader, PrimingCanBeTurnedOffAndWindowChanged) {
  std::string root = write_bundle("hdepic_nopriming");
  Params p({{"path", root + "/assoc_info.json"}, {"use_priming_info", "false"}, {"window_s", "5"}});
  auto recs = open_hdepic(p);
  auto evs = events_of(read_all(find_rec(recs, "VA")));
  for (const auto& e : evs) {
    EXPECT_EQ(e.annotated_prime, kNoTime);
    EXPECT_FALSE(e.annotated_unprimed);
  }
  EXPECT_EQ(find_event(evs, "t2", Action::kPut).window_start, kF0Ns + 15'000'000'000);
  EXPECT_THROW(open_hdepic(Params({{"path", root}, {"windows", "5"}})), ConfigError);
  EXPECT_THROW(open_hdepic(Params({{"path", root}, {"window_s", "-1"}})), ConfigError);
}

TEST(HdepicReader, FramewiseInfoIsPreferredAndInterpolated) {
  std::string root = test::temp_dir("hdepic_framewise");
  write_text(root + "/assoc_info.json", R"({"VC": {"c1": {"name": "pan", "tracks": [
      {"track_id": "a", "time_segment": [1.0, 2.0], "masks": []},
      {"track_id": "late", "time_segment": [1.0, 5.0], "masks": []}]}}})");
  write_text(root + "/frame_times.json", R"({"VC": {"fps": 30, "frame0_tracking_timestamp_us": 1}})");
  write_text(root + "/VC/framewise_info.jsonl",
             "{\"frame_idx\": 0, \"tracking_timestamp_ns\": 5000000000}\n"
             "{\"frame_idx\": 30, \"tracking_timestamp_ns\": 6000000000}\n"
             "\n"
             "{\"frame_idx\": 90, \"tracking_timestamp_ns\": 8000000000}\n");
  write_mps(root + "/VC", 5'000'000);
  auto recs = open_hdepic(params(root));
  ASSERT_EQ(recs.size(), 1u);
  EXPECT_TRUE(recs[0].info.has_gaze);
  auto envs = read_all(recs[0]);
  auto evs = events_of(envs);
  ASSERT_EQ(evs.size(), 2u);  // "late" ends at frame 150, beyond the table
  EXPECT_EQ(find_event(evs, "a", Action::kPick).t_event, 6'000'000'000);
  EXPECT_EQ(find_event(evs, "a", Action::kPut).t_event, 7'000'000'000);  // frame 60, interpolated
  auto errs = errors_of(envs);
  ASSERT_EQ(errs.size(), 1u);
  EXPECT_TRUE(any_error_mentions(errs, "framewise_info.jsonl", "late"));
}

// ---------------------------------------------------------------------------------------------
// Bad input.

template <class E>
std::string error_text(const std::function<void()>& f) {
  try {
    f();
  } catch (const E& e) { return e.what(); }
  ADD_FAILURE() << "no exception";
  return {};
}

TEST(HdepicReader, MissingAndMalformedFilesNameTheFile) {
  std::string root = test::temp_dir("hdepic_bad_files");
  EXPECT_NE(error_text<ConfigError>([&] { open_hdepic(params(root)); }).find(root + "/assoc_info.json"),
            std::string::npos);
  EXPECT_THROW(open_hdepic(Params()), ConfigError);

  write_text(root + "/assoc_info.json", "{\"VA\": {\"x\": ");
  EXPECT_NE(error_text<DataError>([&] { open_hdepic(params(root)); }).find("assoc_info.json"),
            std::string::npos);
  write_text(root + "/assoc_info.json", "[1, 2]");
  EXPECT_NE(error_text<DataError>([&] { open_hdepic(params(root)); }).find("assoc_info.json"),
            std::string::npos);

  write_text(root + "/assoc_info.json", R"({"VA": {"a": {"name": "x", "tracks": []}}})");
  write_text(root + "/mask_info.json", "{oops}");
  EXPECT_NE(error_text<DataError>([&] { open_hdepic(params(root)); }).find("mask_info.json"),
            std::string::npos);
  std::filesystem::remove(root + "/mask_info.json");
  write_text(root + "/eye-gaze-priming/priming_info.json", "{\"VA\": ");
  EXPECT_NE(error_text<DataError>([&] { open_hdepic(params(root)); }).find("priming_info.json"),
            std::string::npos);
  // Not read when turned off.
  EXPECT_NO_THROW(open_hdepic(Params({{"path", root}, {"use_priming_info", "0"}})));
  std::filesystem::remove(root + "/eye-gaze-priming/priming_info.json");
  write_text(root + "/frame_times.json", "{\"VA\": [1]}");
  auto recs = open_hdepic(params(root));
  auto errs = errors_of(read_all(recs[0]));
  EXPECT_TRUE(any_error_mentions(errs, "frame_times.json", "VA"));
}

TEST(HdepicReader, BadTracksAreReportedAndSkipped) {
  std::string root = test::temp_dir("hdepic_bad_tracks");
  write_text(root + "/assoc_info.json", R"({"VA": {
    "a": {"name": "mug", "tracks": [
      {"track_id": "good", "time_segment": [1, 2], "masks": []},
      {"track_id": "backwards", "time_segment": [5, 1], "masks": []},
      {"track_id": "nan", "time_segment": ["NaN", 1], "masks": []},
      {"track_id": "short", "time_segment": [1], "masks": []},
      {"track_id": "nosegment", "masks": []},
      {"track_id": "badmasks", "time_segment": [1, 2], "masks": "m1"},
      {"track_id": "good", "time_segment": [3, 4], "masks": []},
      {"time_segment": [1, 2], "masks": []},
      7]},
    "b": {"name": 3, "tracks": []},
    "c": {"name": "plate", "tracks": [{"track_id": "other", "time_segment": [0.5, 0.6], "masks": []}]}},
    "VB": "nonsense"})");
  write_text(root + "/mask_info.json", R"({"VA": {}})");
  auto recs = open_hdepic(params(root));
  ASSERT_EQ(recs.size(), 2u);
  auto envs = read_all(recs[0]);
  auto evs = events_of(envs);
  EXPECT_EQ(evs.size(), 4u);  // "good" and "other"
  EXPECT_EQ(find_event(evs, "good", Action::kPick).t_event, 1'000'000'000);
  EXPECT_EQ(find_event(evs, "other", Action::kPut).t_event, 600'000'000);
  auto errs = errors_of(envs);
  EXPECT_EQ(errs.size(), 9u);
  for (const char* id : {"backwards", "nan", "short", "nosegment", "badmasks", "good", "#7", "#8"})
    EXPECT_TRUE(any_error_mentions(errs, "assoc_info.json", std::string("track ") + id)) << id;
  EXPECT_TRUE(any_error_mentions(errs, "assoc_info.json", "association b"));
  for (const auto& e : errs) EXPECT_FALSE(e.fatal);

  auto berrs = errors_of(read_all(recs[1]));
  ASSERT_EQ(berrs.size(), 1u);
  EXPECT_TRUE(any_error_mentions(berrs, "assoc_info.json", "video VB"));
}

// Issue 17's finding: a megabyte-long video id became part of a file name and std::filesystem's
// "File name too long" aborted the process. Now it is named, its per-video files are not looked
// for, and its events still come through.
TEST(HdepicReader, AVideoIdTooLongForAFileNameIsNamedAndItsEventsStillRead) {
  std::string root = test::temp_dir("hdepic_long_id");
  const std::string id = "P01-" + std::string(300000, 'x');
  write_text(root + "/assoc_info.json", "{\"" + id + R"(": {"a": {"name": "mug", "tracks": [
      {"track_id": "t", "time_segment": [1, 2], "masks": []}]}}, "VB": {}})");
  auto recs = open_hdepic(params(root));
  ASSERT_EQ(recs.size(), 2u);
  Recording& r = find_rec(recs, id);
  auto envs = read_all(r);
  EXPECT_EQ(events_of(envs).size(), 2u);  // the pick and the put
  auto errs = errors_of(envs);
  EXPECT_TRUE(any_error_mentions(errs, "assoc_info.json", "not a plain file name"));
  EXPECT_TRUE(any_error_mentions(errs, "assoc_info.json", "(300004 bytes)"));
  for (const auto& e : errs) EXPECT_LT(e.message.size(), 1000u);  // the id is not copied whole
}

// Found by the hdepic harness 1.7 M executions into its long run: a frame0 timestamp whose
// nanoseconds overflow int64 (UBSan: signed overflow; unsanitized, the events got wrapped-around
// times). Now each number that would overflow is refused where it is read, naming its file.
TEST(HdepicReader, TimesBeyondTheClocksRangeAreNamedAndNeverOverflow) {
  const std::string one_track = R"({"VA": {"a": {"name": "mug", "tracks": [
      {"track_id": "t", "time_segment": [1, 2], "masks": []}]}}})";
  // A bundle of assoc_info.json (and frame_times.json when given), read whole.
  auto read_bundle = [](const std::string& name, const std::string& assoc, const std::string& frame_times) {
    const std::string root = test::temp_dir(name);
    write_text(root + "/assoc_info.json", assoc);
    if (!frame_times.empty()) write_text(root + "/frame_times.json", frame_times);
    auto recs = open_hdepic(params(root));
    return read_all(recs.at(0));
  };
  auto envs = read_bundle("hdepic_frame0_range", one_track,
                          R"({"VA": {"fps": 62.0, "frame0_tracking_timestamp_us": 133573276035732760}})");
  EXPECT_TRUE(any_error_mentions(errors_of(envs), "frame_times.json", "beyond the device clock's range"));
  auto evs = events_of(envs);
  ASSERT_EQ(evs.size(), 2u);  // unmapped: the annotation's seconds
  EXPECT_EQ(find_event(evs, "t", Action::kPick).t_event, s_to_ns(1.0));

  envs = read_bundle("hdepic_fps_range", one_track, R"({"VA": {"fps": 1e300, "frame0_tracking_timestamp_us": 5}})");
  EXPECT_TRUE(any_error_mentions(errors_of(envs), "frame_times.json", "over 1000"));
  EXPECT_EQ(events_of(envs).size(), 2u);

  envs = read_bundle("hdepic_segment_range", R"({"VA": {"a": {"name": "mug", "tracks": [
      {"track_id": "t", "time_segment": [1, 1e300], "masks": []}]}}})",
                     "");
  EXPECT_TRUE(any_error_mentions(errors_of(envs), "assoc_info.json", "beyond"));
  EXPECT_TRUE(events_of(envs).empty());
}

TEST(HdepicReader, BadMaskEntryLeavesNoLocation) {
  std::string root = test::temp_dir("hdepic_bad_mask");
  write_text(root + "/assoc_info.json", R"({"VA": {"a": {"name": "mug", "tracks": [
      {"track_id": "t", "time_segment": [1, 2], "masks": ["m1", "m2"]}]}}})");
  write_text(root + "/mask_info.json", R"({"VA": {
      "m1": {"frame_number": 30, "3d_location": [1, 2]},
      "m2": {"frame_number": 60, "3d_location": [1, 2, 3]}}})");
  auto recs = open_hdepic(params(root));
  auto envs = read_all(recs[0]);
  auto evs = events_of(envs);
  // m1 is unusable, m2 (frame 60) is the put end's: the one-mask rule applies.
  EXPECT_FALSE(find_event(evs, "t", Action::kPick).has_location);
  EXPECT_TRUE(find_event(evs, "t", Action::kPut).has_location);
  EXPECT_TRUE(any_error_mentions(errors_of(envs), "mask_info.json", "m1"));
}

}  // namespace hdepic_reader_test
}  // namespace pr
