#include "nodes/hdepic_reader.hpp"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <nlohmann/json.hpp>
#include <set>
#include <sstream>

#include "nodes/algo/aria.hpp"
#include "nodes/io/csv.hpp"
#include "nodes/readers/aria_csv.hpp"
#include "nodes/readers/batch_source.hpp"
#include "nodes/readers/paths.hpp"

namespace pr {
namespace {

namespace fs = std::filesystem;
using json = nlohmann::json;

constexpr const char* kNode = "hdepic_reader";
constexpr double kMp4Fps = 30.0;              // HD-EPIC MP4s (frame = round(t·30))
constexpr TimeNs kBatchSpan = 1'000'000'000;  // events of one batch lie within 1 s
constexpr std::size_t kBatchMax = 256;
// Bounds on the times and frames a file may give, so that every conversion to nanoseconds fits
// an int64 (a file's numbers are not to be trusted: an overflow is undefined behaviour).
constexpr double kMaxDeviceUs = 9e15;        // ~285 years of device clock, ×1000 still fits
constexpr double kMaxVideoSeconds = 1e7;     // ~116 days of video
constexpr std::int64_t kMaxFrame = 1'000'000'000;  // ~1 year of frames at 30 fps

json read_json_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) throw DataError(path, "cannot open file");
  std::stringstream ss;
  ss << in.rdbuf();
  try {
    return json::parse(ss.str());
  } catch (const json::exception& e) { throw DataError(path, fmt::format("malformed JSON: {}", e.what())); }
}

bool get_real(const json& j, double& out) {
  if (!j.is_number()) return false;
  out = j.get<double>();
  return std::isfinite(out);
}

bool get_int(const json& j, std::int64_t& out) {
  if (j.is_number_integer()) {
    out = j.get<std::int64_t>();
    return true;
  }
  double d = 0;
  // Integral floats ("30.0") are accepted; JSON writers differ.
  if (get_real(j, d) && d == std::floor(d) && std::abs(d) < 9e15) {
    out = static_cast<std::int64_t>(d);
    return true;
  }
  return false;
}

// Ids may be strings or (in hand-written files) integers.
bool get_id(const json& j, std::string& out) {
  if (j.is_string())
    out = j.get<std::string>();
  else if (j.is_number_integer())
    out = std::to_string(j.get<std::int64_t>());
  else
    return false;
  return !out.empty();
}

bool get_vec3(const json& j, Vec3& out) {
  if (!j.is_array() || j.size() != 3) return false;
  for (int i = 0; i < 3; ++i)
    if (!get_real(j[i], out[i])) return false;
  return true;
}

// Association ids are 16 hex digits: use them as the uid; anything else gets a stable hash.
std::uint64_t object_uid(const std::string& id) {
  if (!id.empty() && id.size() <= 16 &&
      std::all_of(id.begin(), id.end(), [](unsigned char c) { return std::isxdigit(c) != 0; }))
    return std::stoull(id, nullptr, 16);
  std::uint64_t h = 1469598103934665603ull;  // FNV-1a
  for (unsigned char c : id) h = (h ^ c) * 1099511628211ull;
  return h;
}

// A DataError's text without its "where: " prefix (the ErrorReport carries where separately).
std::string what_of(const DataError& e) {
  std::string s = e.what();
  return s.rfind(e.where() + ": ", 0) == 0 ? s.substr(e.where().size() + 2) : s;
}

// The error's text for a report at `file`: the full text if it is about another file.
std::string what_at(const DataError& e, const std::string& file) {
  return e.where() == file ? what_of(e) : e.what();
}

std::string dump_short(const json& j) {
  std::string s = j.dump();
  return s.size() > 60 ? s.substr(0, 57) + "..." : s;
}

/// MP4 frame ↔ device time for one video.
struct TimeMap {
  enum class Kind { kNone, kFrame0, kFramewise } kind = Kind::kNone;
  double fps = kMp4Fps;
  std::int64_t frame0_us = 0;
  std::vector<std::pair<std::int64_t, TimeNs>> frames;  // framewise: sorted by frame, times increasing
  std::string file;

  bool mapped() const { return kind != Kind::kNone; }
  std::int64_t frame_of(double t) const { return std::llround(t * fps); }

  /// Device time of MP4 frame n. Framewise tables are interpolated between listed frames; a
  /// frame outside the table is an error (never extrapolated).
  TimeNs frame_time(std::int64_t n) const {
    switch (kind) {
      case Kind::kNone:
        return s_to_ns(static_cast<double>(n) / fps);
      case Kind::kFrame0: {
        // Integer arithmetic as before, once the sum is known to fit.
        const double offset_us = std::round(static_cast<double>(n) * 1e6 / fps);
        if (!(std::abs(static_cast<double>(frame0_us) + offset_us) < kMaxDeviceUs))
          throw DataError(file, fmt::format("frame {} at {} fps from frame0 {} µs is beyond the device clock's range", n,
                                            fps, frame0_us));
        return (frame0_us + static_cast<std::int64_t>(offset_us)) * 1000;
      }
      case Kind::kFramewise:
        break;
    }
    auto it = std::lower_bound(frames.begin(), frames.end(), n,
                               [](const auto& f, std::int64_t v) { return f.first < v; });
    if (it != frames.end() && it->first == n) return it->second;
    if (it == frames.begin() || it == frames.end())
      throw DataError(file, fmt::format("frame {} outside the table (frames {}..{})", n, frames.front().first,
                                        frames.back().first));
    auto lo = it - 1;
    double a = static_cast<double>(n - lo->first) / static_cast<double>(it->first - lo->first);
    // The difference in double: two int64 times of a file may differ by more than an int64 holds.
    return lo->second + std::llround(a * (static_cast<double>(it->second) - static_cast<double>(lo->second)));
  }

  /// Event time of MP4 second t: device time of its frame, or the seconds themselves unmapped.
  TimeNs event_time(double t) const { return mapped() ? frame_time(frame_of(t)) : s_to_ns(t); }
};

TimeMap read_framewise(const std::string& path) {
  TimeMap m;
  m.kind = TimeMap::Kind::kFramewise;
  m.file = path;
  std::ifstream in(path, std::ios::binary);
  if (!in) throw DataError(path, "cannot open file");
  std::string line;
  std::size_t n = 0;
  while (std::getline(in, line)) {
    ++n;
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    std::string where = fmt::format("{}:{}", path, n);
    json j;
    try {
      j = json::parse(line);
    } catch (const json::exception& e) {
      throw DataError(where, fmt::format("malformed JSON: {}", e.what()));
    }
    if (!j.is_object()) throw DataError(where, "line is not a JSON object");
    const json* fj = nullptr;
    for (const char* k : {"frame", "frame_number", "frame_idx"})
      if (j.contains(k)) {
        fj = &j[k];
        break;
      }
    std::int64_t frame = 0, t = 0;
    if (!fj || !get_int(*fj, frame) || frame < 0)
      throw DataError(where, "no non-negative integer 'frame', 'frame_number' or 'frame_idx'");
    if (j.contains("tracking_timestamp_ns") && get_int(j["tracking_timestamp_ns"], t)) {
    } else if (j.contains("tracking_timestamp_us") && get_int(j["tracking_timestamp_us"], t)) {
      if (std::abs(static_cast<double>(t)) >= kMaxDeviceUs)
        throw DataError(where, fmt::format("tracking_timestamp_us {} is beyond the device clock's range", t));
      t *= 1000;
    } else {
      throw DataError(where, "no integer 'tracking_timestamp_ns'");
    }
    m.frames.emplace_back(frame, t);
  }
  if (m.frames.empty()) throw DataError(path, "no frames");
  std::sort(m.frames.begin(), m.frames.end());
  for (std::size_t i = 1; i < m.frames.size(); ++i) {
    if (m.frames[i].first == m.frames[i - 1].first)
      throw DataError(path, fmt::format("frame {} listed twice", m.frames[i].first));
    if (m.frames[i].second <= m.frames[i - 1].second)
      throw DataError(path,
                      fmt::format("tracking_timestamp_ns does not increase at frame {}", m.frames[i].first));
  }
  return m;
}

/// Emits the events of one video in t_event order, one batch per run within kBatchSpan.
class EventSource : public Source {
 public:
  explicit EventSource(std::vector<Event> events) : events_(std::move(events)) {}
  std::string name() const override { return "events"; }
  bool next(Envelope& out) override {
    if (i_ >= events_.size()) return false;
    EventBatch b;
    TimeNs t0 = events_[i_].t_event;
    while (i_ < events_.size() && b.events.size() < kBatchMax && events_[i_].t_event - t0 <= kBatchSpan)
      b.events.push_back(std::move(events_[i_++]));
    out = make_envelope(0, 0, t0, std::move(b));
    return true;
  }

 private:
  std::vector<Event> events_;
  std::size_t i_ = 0;
};

struct Bundle {
  std::string root, assoc_path, mask_path, frame_times_path, priming_path;
  json assoc, masks, frame_times, priming;
  bool has_masks = false, has_frame_times = false, has_priming = false;
  double window_s = 10;
};

struct Mask {
  std::int64_t frame = 0;
  Vec3 location;
};

struct TrackRef {
  std::string assoc_id;
  std::size_t pick = 0, put = 0;  // indices into the video's events
  std::int64_t pick_frame = 0, put_frame = 0;
};

class VideoBuilder {
 public:
  VideoBuilder(const Bundle& b, std::string vid) : b_(b), vid_(std::move(vid)) {}

  Recording build() {
    Recording rec;
    rec.info.dataset = "hdepic";
    rec.info.recording = vid_;
    rec.info.source = b_.root;
    rec.info.world_up = 'z';
    rec.info.has_events = true;
    rec.info.device_T_gaze = aria::default_device_T_cpf();
    rec_ = &rec;

    const bool safe_id = plain_file_name(vid_);
    if (!safe_id)
      error(b_.assoc_path, fmt::format("video id '{}' is not a plain file name (a separator, '..', or over 255 bytes): "
                                       "no per-video files read",
                                       shown_name(vid_)));
    if (safe_id) load_time_map();
    const json& video = b_.assoc.at(vid_);
    if (!video.is_object()) {
      error(b_.assoc_path,
            fmt::format("video {}: expected an object of associations, got {}", vid_, dump_short(video)));
    } else {
      for (const auto& [aid, assoc] : video.items()) read_association(aid, assoc);
    }
    if (b_.has_priming) apply_priming();
    if (safe_id) open_mps(rec);

    notes_.push_back(map_.kind == TimeMap::Kind::kFrame0      ? "times: device time from frame_times.json"
                     : map_.kind == TimeMap::Kind::kFramewise ? "times: device time from framewise_info.jsonl"
                                                              : "times: MP4 seconds (no time mapping)");
    if (!b_.has_masks)
      notes_.push_back("no mask_info.json: events have no 3-D location");
    else if (missing_masks_ > 0)
      notes_.push_back(fmt::format("{} mask ids not in mask_info.json", missing_masks_));
    if (primed_ > 0) notes_.push_back(fmt::format("priming_info.json labels {} events", primed_));
    notes_.push_back("device_T_gaze: Gen1 DVT-S CAD default");
    for (std::size_t i = 0; i < notes_.size(); ++i) rec.info.notes += (i ? "; " : "") + notes_[i];

    std::stable_sort(events_.begin(), events_.end(), [](const Event& a, const Event& c) {
      if (a.t_event != c.t_event) return a.t_event < c.t_event;
      if (a.key != c.key) return a.key < c.key;
      return a.action < c.action;
    });
    // Last source: at equal t_capture the merger sends pose and gaze before the events.
    rec.sources.push_back(std::make_unique<EventSource>(std::move(events_)));
    rec_ = nullptr;
    return rec;
  }

 private:
  void error(const std::string& where, const std::string& msg) {
    spdlog::warn("{}: {}", where, msg);
    rec_->preamble.push_back(error_envelope(kNode, where, msg));
  }

  void load_time_map() {
    std::string fw = (fs::path(b_.root) / vid_ / "framewise_info.jsonl").string();
    if (fs::exists(fw)) {
      try {
        map_ = read_framewise(fw);
        return;
      } catch (const DataError& e) {
        error(e.where(), fmt::format("video {}: framewise_info.jsonl unusable: {}", vid_, what_of(e)));
      }
    }
    if (!b_.has_frame_times || !b_.frame_times.contains(vid_)) return;
    const json& e = b_.frame_times[vid_];
    std::int64_t f0 = 0;
    double fps = kMp4Fps;
    if (!e.is_object() || !e.contains("frame0_tracking_timestamp_us") ||
        !get_int(e["frame0_tracking_timestamp_us"], f0)) {
      error(b_.frame_times_path,
            fmt::format("video {}: expected {{\"fps\", \"frame0_tracking_timestamp_us\": int}}, got {}", vid_,
                        dump_short(e)));
      return;
    }
    if (e.contains("fps") && (!get_real(e["fps"], fps) || fps <= 0)) {
      error(b_.frame_times_path,
            fmt::format("video {}: fps {} is not a positive number", vid_, dump_short(e["fps"])));
      return;
    }
    if (fps > 1000) {  // llround(t · fps) must fit
      error(b_.frame_times_path, fmt::format("video {}: fps {} is over 1000", vid_, fps));
      return;
    }
    if (std::abs(static_cast<double>(f0)) >= kMaxDeviceUs) {
      error(b_.frame_times_path,
            fmt::format("video {}: frame0_tracking_timestamp_us {} is beyond the device clock's range", vid_, f0));
      return;
    }
    map_.kind = TimeMap::Kind::kFrame0;
    map_.fps = fps;
    map_.frame0_us = f0;
    map_.file = b_.frame_times_path;
  }

  // The usable masks of a track (ids found in mask_info.json with valid fields).
  std::vector<Mask> resolve_masks(const json& ids) {
    std::vector<Mask> out;
    if (!b_.has_masks) return out;
    const json* vm = nullptr;
    if (b_.masks.contains(vid_) && b_.masks[vid_].is_object()) vm = &b_.masks[vid_];
    for (const auto& idj : ids) {
      std::string id;
      get_id(idj, id);
      if (!vm || !vm->contains(id)) {
        ++missing_masks_;
        continue;
      }
      const json& m = (*vm)[id];
      Mask mk;
      if (!m.is_object() || !m.contains("frame_number") || !get_int(m["frame_number"], mk.frame) ||
          mk.frame < 0 || !m.contains("3d_location") || !get_vec3(m["3d_location"], mk.location)) {
        if (bad_masks_.insert(id).second)
          error(b_.mask_path, fmt::format("video {} mask {}: needs frame_number (int >= 0) and 3d_location "
                                          "(3 finite numbers), got {}",
                                          vid_, id, dump_short(m)));
        continue;
      }
      out.push_back(mk);
    }
    return out;
  }

  void read_association(const std::string& aid, const json& a) {
    std::string where = b_.assoc_path;
    if (!a.is_object() || !a.contains("name") || !a["name"].is_string() || !a.contains("tracks") ||
        !a["tracks"].is_array()) {
      error(where, fmt::format("video {} association {}: expected {{name: str, tracks: [...]}}, got {}", vid_,
                               aid, dump_short(a)));
      return;
    }
    std::string name = a["name"].get<std::string>();
    std::size_t i = 0;
    for (const auto& t : a["tracks"]) {
      try {
        read_track(aid, name, t);
      } catch (const DataError& e) {
        error(where, fmt::format("video {} association {} track {}: {}; track skipped", vid_, aid,
                                 track_label(t, i), what_at(e, where)));
      }
      ++i;
    }
  }

  static std::string track_label(const json& t, std::size_t i) {
    std::string id;
    if (t.is_object() && t.contains("track_id") && get_id(t["track_id"], id)) return id;
    return fmt::format("#{}", i);
  }

  // Throws a DataError for a bad track (its where() is the file; the caller adds ids).
  void read_track(const std::string& aid, const std::string& name, const json& t) {
    auto bad = [&](const std::string& msg) -> DataError { return DataError(b_.assoc_path, msg); };
    std::string tid;
    if (!t.is_object()) throw bad(fmt::format("expected an object, got {}", dump_short(t)));
    if (!t.contains("track_id") || !get_id(t["track_id"], tid)) throw bad("no track_id (string)");
    if (tracks_.count(tid)) throw bad("duplicate track_id in this video");
    if (!t.contains("time_segment") || !t["time_segment"].is_array() || t["time_segment"].size() != 2)
      throw bad("time_segment is not [start_s, end_s]");
    double ts = 0, te = 0;
    if (!get_real(t["time_segment"][0], ts) || !get_real(t["time_segment"][1], te))
      throw bad(fmt::format("time_segment {} is not two finite numbers", dump_short(t["time_segment"])));
    if (ts < 0) throw bad(fmt::format("time_segment start {} is negative", ts));
    if (te < ts) throw bad(fmt::format("time_segment end {} is before start {}", te, ts));
    if (te > kMaxVideoSeconds) throw bad(fmt::format("time_segment end {} s is beyond {:g} s of video", te, kMaxVideoSeconds));
    if (!t.contains("masks") || !t["masks"].is_array()) throw bad("masks is not an array");
    for (const auto& m : t["masks"]) {
      std::string id;
      if (!get_id(m, id)) throw bad(fmt::format("mask id {} is not a string", dump_short(m)));
    }

    Event pick, put;
    pick.action = Action::kPick;
    put.action = Action::kPut;
    for (Event* e : {&pick, &put}) {
      e->object_uid = object_uid(aid);
      e->object = name;
      e->key = tid;
      e->source = "annotation";
      e->has_location = false;
    }
    TrackRef ref;
    ref.assoc_id = aid;
    ref.pick_frame = map_.frame_of(ts);
    ref.put_frame = map_.frame_of(te);
    pick.t_event = map_.event_time(ts);  // may throw (framewise table too short)
    put.t_event = map_.event_time(te);
    put.window_start = std::max(put.t_event - s_to_ns(b_.window_s), pick.t_event);

    // Pick takes the mask nearest its frame, put the one nearest its frame (ties: the earlier
    // mask for the pick, the later for the put). A single mask goes to the nearer end only.
    std::vector<Mask> masks = resolve_masks(t["masks"]);
    auto dist = [](std::int64_t a, std::int64_t b) { return a > b ? a - b : b - a; };
    if (masks.size() == 1) {
      bool to_pick = dist(masks[0].frame, ref.pick_frame) <= dist(masks[0].frame, ref.put_frame);
      Event& e = to_pick ? pick : put;
      e.target = Target::point(masks[0].location);
      e.has_location = true;
    } else if (masks.size() >= 2) {
      const Mask* mp = &masks[0];
      const Mask* mq = &masks[0];
      for (const Mask& m : masks) {
        std::int64_t dp = dist(m.frame, ref.pick_frame), bp = dist(mp->frame, ref.pick_frame);
        if (dp < bp || (dp == bp && m.frame < mp->frame)) mp = &m;
        std::int64_t dq = dist(m.frame, ref.put_frame), bq = dist(mq->frame, ref.put_frame);
        if (dq < bq || (dq == bq && m.frame > mq->frame)) mq = &m;
      }
      pick.target = Target::point(mp->location);
      put.target = Target::point(mq->location);
      pick.has_location = put.has_location = true;
    }

    ref.pick = events_.size();
    events_.push_back(std::move(pick));
    ref.put = events_.size();
    events_.push_back(std::move(put));
    assoc_tracks_[aid].push_back(tid);
    tracks_.emplace(tid, ref);
  }

  // priming_info.json: {video: {object_id: {start|end: {frame, 3d_location, prime_stats: {frame_primed}}}}}.
  void apply_priming() {
    if (!b_.priming.contains(vid_)) return;
    const std::string& where = b_.priming_path;
    const json& pv = b_.priming[vid_];
    if (!pv.is_object()) {
      error(where, fmt::format("video {}: expected an object of objects, got {}", vid_, dump_short(pv)));
      return;
    }
    for (const auto& [oid, obj] : pv.items()) {
      if (!obj.is_object()) {
        error(where,
              fmt::format("video {} object {}: expected {{start, end}}, got {}", vid_, oid, dump_short(obj)));
        continue;
      }
      for (const char* side : {"start", "end"}) {
        if (!obj.contains(side)) continue;
        try {
          apply_prime(oid, side, obj[side]);
        } catch (const DataError& e) {
          error(where,
                fmt::format("video {} object {} {}: {}; label ignored", vid_, oid, side, what_at(e, where)));
        }
      }
    }
  }

  void apply_prime(const std::string& oid, const std::string& side, const json& ev) {
    auto bad = [&](const std::string& msg) -> DataError { return DataError(b_.priming_path, msg); };
    bool start = side == "start";
    if (!ev.is_object()) throw bad(fmt::format("expected an object, got {}", dump_short(ev)));
    std::int64_t primed = 0;
    if (!ev.contains("prime_stats") || !ev["prime_stats"].is_object() ||
        !ev["prime_stats"].contains("frame_primed") || !get_int(ev["prime_stats"]["frame_primed"], primed) ||
        primed < -2 || primed > kMaxFrame)
      throw bad(fmt::format("prime_stats.frame_primed is not an integer in -2..{}", kMaxFrame));
    std::int64_t frame = 0;
    bool has_frame = ev.contains("frame") && get_int(ev["frame"], frame);

    const TrackRef* ref = nullptr;
    if (auto it = tracks_.find(oid); it != tracks_.end()) {
      ref = &it->second;
    } else if (auto at = assoc_tracks_.find(oid); at != assoc_tracks_.end()) {
      const auto& tids = at->second;
      if (tids.size() == 1) {
        ref = &tracks_.at(tids[0]);
      } else {
        if (!has_frame)
          throw bad(fmt::format("association has {} tracks and the label has no frame", tids.size()));
        std::int64_t best = -1;
        bool tie = false;
        for (const auto& tid : tids) {
          const TrackRef& r = tracks_.at(tid);
          std::int64_t d = std::abs((start ? r.pick_frame : r.put_frame) - frame);
          if (best < 0 || d < best) {
            best = d;
            ref = &r;
            tie = false;
          } else if (d == best)
            tie = true;
        }
        if (tie) throw bad(fmt::format("frame {} is equally near two tracks of the association", frame));
      }
    } else {
      throw bad("matches no track_id or association id of this video in assoc_info.json");
    }
    Event& e = events_[start ? ref->pick : ref->put];
    if (primed >= 0) {
      e.annotated_prime = map_.frame_time(primed);  // may throw (framewise table too short)
      e.annotated_unprimed = false;
    } else {
      e.annotated_prime = kNoTime;
      e.annotated_unprimed = true;  // −1 not primed, −2 excluded
    }
    ++primed_;
  }

  void open_mps(Recording& rec) {
    fs::path mps = fs::path(b_.root) / vid_ / "mps";
    std::string traj = (mps / "slam" / "closed_loop_trajectory.csv").string();
    std::string gaze = (mps / "eye_gaze" / "general_eye_gaze.csv").string();
    if (!fs::exists(gaze)) gaze = (mps / "eye_gaze" / "personalized_eye_gaze.csv").string();
    bool has_traj = fs::exists(traj), has_gaze = fs::exists(gaze);
    if (!has_traj && !has_gaze) {
      notes_.push_back("no MPS data");
      return;
    }
    if (!map_.mapped()) {
      error(mps.string(), fmt::format("video {}: MPS data present but no MP4-to-device time mapping "
                                      "(frame_times.json entry or {}/framewise_info.jsonl): MPS not read",
                                      vid_, vid_));
      return;
    }
    if (!has_traj || !has_gaze) {
      error(mps.string(), fmt::format("video {}: {} missing: MPS not read", vid_,
                                      has_traj ? "eye gaze (general/personalized_eye_gaze.csv)"
                                               : "slam/closed_loop_trajectory.csv"));
      return;
    }
    std::unique_ptr<Source> ts, gs;
    std::string schema;
    try {
      ts = open_closed_loop_trajectory(traj);
      gs = open_eye_gaze(gaze, &schema);
    } catch (const DataError& e) {
      error(e.where(), fmt::format("video {}: {}; MPS not read", vid_, what_of(e)));
      return;
    }
    rec.sources.push_back(std::move(ts));
    rec.sources.push_back(std::move(gs));
    rec.info.has_pose = rec.info.has_gaze = true;
    notes_.push_back(fmt::format("gaze: {} ({} schema)", fs::path(gaze).filename().string(), schema));
  }

  const Bundle& b_;
  std::string vid_;
  Recording* rec_ = nullptr;
  TimeMap map_;
  std::vector<Event> events_;
  std::map<std::string, TrackRef> tracks_;
  std::map<std::string, std::vector<std::string>> assoc_tracks_;
  std::set<std::string> bad_masks_;
  std::vector<std::string> notes_;
  int missing_masks_ = 0, primed_ = 0;
};

// Reads an optional top-level JSON file, which must be an object.
bool read_optional(const std::string& path, json& out) {
  if (!fs::exists(path)) return false;
  out = read_json_file(path);
  if (!out.is_object()) throw DataError(path, "expected a JSON object keyed by video id");
  return true;
}

void open_bundle(const std::string& path, double window_s, bool use_priming, std::vector<Recording>& out) {
  Bundle b;
  b.window_s = window_s;
  std::error_code ec;
  if (fs::is_directory(path, ec)) {
    b.root = path;
    b.assoc_path = (fs::path(path) / "assoc_info.json").string();
  } else {
    b.assoc_path = path;
    b.root = fs::path(path).parent_path().string();
    if (b.root.empty()) b.root = ".";
  }
  if (!fs::is_regular_file(b.assoc_path, ec))
    throw ConfigError(fmt::format("{}: no assoc_info.json at {}", kNode, b.assoc_path));
  b.assoc = read_json_file(b.assoc_path);
  if (!b.assoc.is_object()) throw DataError(b.assoc_path, "expected a JSON object keyed by video id");

  fs::path root(b.root);
  b.mask_path = (root / "mask_info.json").string();
  b.frame_times_path = (root / "frame_times.json").string();
  b.priming_path = (root / "eye-gaze-priming" / "priming_info.json").string();
  b.has_masks = read_optional(b.mask_path, b.masks);
  b.has_frame_times = read_optional(b.frame_times_path, b.frame_times);
  b.has_priming = use_priming && read_optional(b.priming_path, b.priming);
  if (b.has_priming)
    for (const auto& [vid, v] : b.priming.items())
      if (!b.assoc.contains(vid))
        spdlog::warn("{}: video {} is not in assoc_info.json, ignored", b.priming_path, vid);

  std::vector<std::string> vids;
  for (const auto& [vid, v] : b.assoc.items()) vids.push_back(vid);
  std::sort(vids.begin(), vids.end());
  for (const auto& vid : vids) out.push_back(VideoBuilder(b, vid).build());
}

}  // namespace

std::vector<Recording> open_hdepic(const Params& p) {
  std::vector<std::string> paths = p.list("path");
  if (paths.empty()) throw ConfigError(fmt::format("{}: missing required parameter 'path'", kNode));
  double window_s = p.real("window_s", 10.0);
  if (window_s <= 0) throw ConfigError(fmt::format("{}: window_s={} must be positive", kNode, window_s));
  bool use_priming = p.flag("use_priming_info", true);
  p.check_all_used(kNode);
  std::vector<Recording> out;
  for (const auto& path : paths) open_bundle(path, window_s, use_priming, out);
  return out;
}

}  // namespace pr
