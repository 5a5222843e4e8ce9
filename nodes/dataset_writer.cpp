#include "nodes/dataset_writer.hpp"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <cmath>
#include <fcntl.h>
#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <iostream>
#include <nlohmann/json.hpp>
#include <random>
#include <spdlog/spdlog.h>
#include <sys/file.h>
#include <unistd.h>

#include "nodes/io/atomic_file.hpp"
#include "nodes/io/csv.hpp"
#include "nodes/feature_encoder.hpp"
#include "nodes/io/json_stream.hpp"
#include "nodes/io/npy.hpp"
#include "nodes/io/output_error.hpp"
#include "nodes/io/sorted_merge.hpp"

namespace fs = std::filesystem;
using ordered_json = nlohmann::ordered_json;  // keys keep their order: stable files

namespace pr {

SequenceStats sequence_stats(const Sequence& s) {
  SequenceStats st;
  st.prime_gap_s = ns_to_s(s.event.t_event - s.t_prime);
  if (s.n_frames <= 0 || s.joints.size() < 3) return st;
  st.duration_s = (s.n_frames - 1) / 20.0;
  const BodyPose& first = s.joints[1];
  for (std::size_t n = 1; n + 1 < s.joints.size(); ++n) {
    st.body_movement_m = std::max(st.body_movement_m, (s.joints[n][0] - first[0]).norm());
    for (int w : {20, 21}) st.hand_movement_m = std::max(st.hand_movement_m, (s.joints[n][w] - first[w]).norm());
  }
  return st;
}

std::map<std::string, std::string> split_recordings(std::vector<std::string> ids, std::uint64_t seed,
                                                    double train_fraction) {
  std::sort(ids.begin(), ids.end());
  ids.erase(std::unique(ids.begin(), ids.end()), ids.end());
  // Fisher-Yates on mt19937_64's raw output: the same order on every platform (std::shuffle's
  // algorithm is implementation-defined).
  std::mt19937_64 rng(seed);
  for (std::size_t i = ids.size(); i > 1; --i) std::swap(ids[i - 1], ids[rng() % i]);
  const auto n_train = static_cast<std::size_t>(std::llround(train_fraction * static_cast<double>(ids.size())));
  std::map<std::string, std::string> out;
  for (std::size_t i = 0; i < ids.size(); ++i) out[ids[i]] = i < n_train ? "train" : "test";
  return out;
}

namespace {

ordered_json vec(const Vec3& v) { return ordered_json::array({v.x(), v.y(), v.z()}); }

std::vector<float> frames_f32(const std::vector<BodyPose>& joints, std::size_t from, std::size_t to) {
  std::vector<float> out;
  out.reserve((to - from) * kBodyJoints * 3);
  for (std::size_t f = from; f < to; ++f)
    for (const auto& j : joints[f])
      for (int k = 0; k < 3; ++k) out.push_back(static_cast<float>(j[k]));
  return out;
}

std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) { if (c == '"') q += '"'; q += c; }
  return q + "\"";
}

std::FILE* open_or_throw(const std::string& path, const char* mode) {
  std::FILE* f = std::fopen(path.c_str(), mode);
  if (!f) throw OutputError(fmt::format("{}: cannot open ({})", path, std::strerror(errno)));
  return f;
}

void put(std::FILE* f, std::string_view text, const std::string& path) {
  if (std::fwrite(text.data(), 1, text.size(), f) != text.size())
    throw OutputError(fmt::format("{}: write failed ({})", path, std::strerror(errno)));
}

// A file streamed under a temp name and renamed into place by commit(); dropped if never committed.
class AtomicStream {
 public:
  explicit AtomicStream(std::string path)
      : path_(std::move(path)), tmp_(temp_name_for(path_)), f_(open_or_throw(tmp_, "wb")) {}
  ~AtomicStream() {
    if (!f_) return;
    std::fclose(f_);
    std::remove(tmp_.c_str());
  }
  AtomicStream(const AtomicStream&) = delete;
  AtomicStream& operator=(const AtomicStream&) = delete;
  void write(std::string_view text) { put(f_, text, tmp_); }
  void commit() {
    const int rc = std::fclose(f_);
    f_ = nullptr;
    if (rc != 0) {
      std::remove(tmp_.c_str());
      throw OutputError(tmp_ + ": close failed");
    }
    fs::rename(tmp_, path_);
  }

 private:
  std::string path_, tmp_;
  std::FILE* f_;
};

// fsync a file or a folder, so that what a journal line points to is on disk before the line.
void sync_path(const std::string& path) {
  const int fd = ::open(path.c_str(), O_RDONLY | O_CLOEXEC);
  if (fd < 0) throw OutputError(fmt::format("{}: cannot open to sync ({})", path, std::strerror(errno)));
  const int rc = ::fsync(fd), err = errno;
  ::close(fd);
  if (rc != 0) throw OutputError(fmt::format("{}: fsync failed ({})", path, std::strerror(err)));
}

constexpr std::string_view kDiscardedHeader = "dataset,recording,key,action,t_event_s,stage,reason,window_start_s\n";
const char* const kSubfolders[] = {"joints", "context", "features", "conditions", "gaze"};

std::string discard_row(const std::string& dataset, const std::string& recording, const std::string& key,
                        const std::string& action, TimeNs t_event, const std::string& stage, const std::string& reason,
                        TimeNs window_start) {
  return fmt::format("{},{},{},{},{:.6f},{},{},{}\n", csv_field(dataset), csv_field(recording), csv_field(key), action,
                     ns_to_s(t_event), csv_field(stage), csv_field(reason),
                     window_start == kNoTime ? "" : fmt::format("{:.6f}", ns_to_s(window_start)));
}

// What makes a journaled discard or error the same one again (fields joined by NUL).
std::string joined(std::initializer_list<std::string_view> parts) {
  std::string k;
  for (const auto p : parts) {
    k += p;
    k += '\0';
  }
  return k;
}
std::string discard_key(const std::string& dataset, const std::string& recording, const std::string& key,
                        const std::string& action, TimeNs t_event) {
  return joined({dataset, recording, key, action, std::to_string(t_event)});
}
std::string error_key(const std::string& node, const std::string& where, const std::string& message) {
  return joined({node, where, message});
}

std::string error_line(const ErrorReport& e) {
  return ordered_json{{"type", "error"}, {"node", e.node}, {"where", e.where}, {"message", e.message}}.dump() + "\n";
}

std::string journal_of(const std::string& out) { return (fs::path(out) / "journal.jsonl").string(); }

// The split side of a recording ("" when its stream never said which recording it is).
const std::string& side_of(const std::map<std::string, std::map<std::string, std::string>>& split,
                           const std::string& dataset, const std::string& recording) {
  static const std::string none;
  const auto d = split.find(dataset);
  if (d == split.end()) return none;
  const auto r = d->second.find(recording);
  return r == d->second.end() ? none : r->second;
}

// The sequence's index.json object, less "split" (known only once all recordings are).
ordered_json sequence_entry(const Sequence& s, const SequenceStats& st) {
  ordered_json t = {{"center", vec(s.event.target.center)}};
  if (s.event.target.has_box) {
    t["min"] = vec(s.event.target.min);
    t["max"] = vec(s.event.target.max);
  }
  ordered_json j = {{"id", s.id},
            {"dataset", s.dataset},
            {"recording", s.recording},
            {"object", s.event.object},
            {"object_uid", s.event.object_uid},
            {"action", to_string(s.event.action)},
            {"event_source", s.event.source},
            {"t_event", ns_to_s(s.event.t_event)},
            {"t_prime", ns_to_s(s.t_prime)},
            {"window_start", s.event.window_start == kNoTime ? ordered_json(nullptr) : ordered_json(ns_to_s(s.event.window_start))},
            {"prime_kind", s.prime_kind},
            {"prime_frame", s.prime_frame},
            {"first_frame", s.first_frame},
            {"n_frames", s.n_frames},
            {"has_motion", s.n_frames > 0},
            {"target", t},
            {"text", s.text},
            {"prime_gap_s", st.prime_gap_s}};
  j["frame"] = s.canonical ? "canonical" : "world";
  if (s.canonical) {
    const auto& c = s.canonical_transform;
    j["canonical_transform"] = {{"floor", c[0]}, {"origin_xz", {c[1], c[2]}}, {"q0_wxyz", {c[3], c[4], c[5], c[6]}}};
    j["features"] = "features/" + s.id + ".npy";
    j["conditions"] = "conditions/" + s.id + ".npy";
  }
  if (s.n_frames > 0) {
    j["joints"] = "joints/" + s.id + ".npy";
    j["context"] = "context/" + s.id + ".npy";
    if (s.gaze.size() == static_cast<std::size_t>(s.n_frames) * 3) j["gaze"] = "gaze/" + s.id + ".npy";
    j["duration_s"] = st.duration_s;
    j["body_movement_m"] = st.body_movement_m;
    j["hand_movement_m"] = st.hand_movement_m;
  }
  return j;
}

}  // namespace

DatasetWriter::DatasetWriter(const Params& p)
    : out_(p.required("out")),
      seed_(static_cast<std::uint64_t>(p.integer("split_seed", 0))),
      train_fraction_(p.real("train_fraction", 0.7)),
      print_(p.flag("print", true)),
      live_(p.flag("live", false)),
      save_feature_stats_(p.flag("feature_stats", false)),
      index_every_(p.integer("index_every", 20)),
      index_interval_s_(p.real("index_interval_s", 5)) {
  if (train_fraction_ < 0 || train_fraction_ > 1) throw ConfigError("dataset_writer: train_fraction must be in [0, 1]");
  if (index_every_ < 0) throw ConfigError("dataset_writer: index_every must be >= 0 (0: off)");
  if (!(index_interval_s_ >= 0)) throw ConfigError("dataset_writer: index_interval_s must be >= 0 (0: off)");
  while (out_.size() > 1 && out_.back() == '/') out_.pop_back();
  staging_ = staging_folder_for(out_);
  dir_ = live_ ? out_ : staging_;
  if (live_) {
    // Checked here (nothing is created before the first message) so that a wrong `out` is a usage error.
    std::error_code ec;
    if (fs::exists(out_, ec) && !fs::is_directory(out_, ec))
      throw ConfigError(fmt::format("dataset_writer: {} exists and is not a folder", out_));
    if (fs::exists(fs::path(out_) / "index.json", ec) && !fs::exists(journal_of(out_), ec))
      throw ConfigError(fmt::format("dataset_writer: {} holds an offline dataset (index.json, no journal.jsonl); "
                                    "live=true continues only a live one",
                                    out_));
  }
  p.check_all_used(type());
}

DatasetWriter::~DatasetWriter() {
  if (spill_) std::fclose(spill_);
  if (discarded_csv_) std::fclose(discarded_csv_);
  if (journal_fd_ >= 0) ::close(journal_fd_);  // also releases the lock
  // A run that never finished leaves no half-written dataset behind (live: what is journaled stays).
  if (!live_ && staged_ && !finished_) {
    std::error_code ec;
    fs::remove_all(staging_, ec);
  }
}

void DatasetWriter::ensure_staging() {
  if (staged_) return;
  std::error_code ec;
  fs::remove_all(staging_, ec);
  for (const char* sub : kSubfolders) {
    if (fs::create_directories(fs::path(staging_) / sub, ec); ec)
      throw OutputError(fmt::format("{}/{}: cannot create ({})", staging_, sub, ec.message()));
  }
  spill_ = open_or_throw((fs::path(staging_) / ".index-entries.jsonl").string(), "w+b");
  discarded_csv_ = open_or_throw((fs::path(staging_) / "discarded.csv").string(), "wb");
  put(discarded_csv_, kDiscardedHeader, staging_);
  staged_ = true;
}

std::vector<std::string> DatasetWriter::write_sequence_files(const Sequence& s) {
  std::vector<std::string> written;
  auto npy = [&](const char* sub, const std::vector<std::size_t>& shape, const std::vector<float>& data) {
    written.push_back((fs::path(dir_) / sub / (s.id + ".npy")).string());
    write_npy_f32(written.back(), shape, data.data());
  };
  if (s.n_frames > 0) {
    const std::size_t n = static_cast<std::size_t>(s.n_frames);
    npy("joints", {n, kBodyJoints, 3}, frames_f32(s.joints, 1, n + 1));
    const std::vector<BodyPose> ctx = {s.joints.front(), s.joints.back()};
    npy("context", {2, kBodyJoints, 3}, frames_f32(ctx, 0, 2));
    if (s.gaze.size() == n * 3) npy("gaze", {n, 3}, std::vector<float>(s.gaze.begin(), s.gaze.end()));
  }
  if (s.canonical && !s.features.empty()) {
    const std::size_t n = s.features.size() / motion::kFeatureDim;
    npy("features", {n, static_cast<std::size_t>(motion::kFeatureDim)}, std::vector<float>(s.features.begin(), s.features.end()));
    npy("conditions", {s.conditions.size()}, std::vector<float>(s.conditions.begin(), s.conditions.end()));
  }
  return written;
}

void DatasetWriter::add_stats(const std::string& dataset, const std::string& recording, const SequenceStats& st,
                              bool has_motion) {
  for (const std::string& key : {dataset, std::string("all")}) {
    // Counts only: the means are summed in id order by write_index, so they do not depend on the
    // order in which streams delivered their sequences (a merge of shards gives the same bits).
    DatasetStats& d = stats_[key];
    ++d.sequences;
    ++d.per_recording[dataset + "/" + recording];
    if (!has_motion) ++d.no_motion;
  }
}

void DatasetWriter::count_discard(const std::string& dataset, const std::string& reason) {
  ++discarded_[reason];
  ++discarded_by_dataset_[dataset][reason];
}

void DatasetWriter::write_sequence(const Sequence& s) {
  if (const auto it = ids_.find(s.id); it != ids_.end()) {
    if (it->second) {  // live: an earlier session journaled it, so this is the same sequence again
      ++duplicates_;
      spdlog::debug("dataset_writer: {} is already in {}; skipped", s.id, journal_of(out_));
      return;
    }
    const ErrorReport e{type(), s.id, "duplicate sequence id; second one skipped", false};
    ++error_count_;
    errors_.push_back(e);
    spdlog::error("dataset_writer: duplicate sequence id {}", s.id);
    if (live_) append_journal(error_line(e));
    return;
  }
  ids_.emplace(s.id, false);
  const SequenceStats st = sequence_stats(s);
  const std::vector<std::string> files = write_sequence_files(s);
  if (s.canonical && !s.features.empty()) {
    const auto n = static_cast<Eigen::Index>(s.features.size() / motion::kFeatureDim);
    feature_stats_[s.dataset + "/" + s.recording].add(Eigen::Map<const motion::Features>(s.features.data(), n, motion::kFeatureDim));
  }
  const ordered_json j = sequence_entry(s, st);
  if (live_) {
    // The files are durable before the line that says the sequence is complete.
    std::set<std::string> folders;
    for (const auto& f : files) {
      sync_path(f);
      folders.insert(fs::path(f).parent_path().string());
    }
    for (const auto& d : folders) sync_path(d);
    ordered_json line = {{"type", "sequence"}};
    line.update(j);
    const std::string text = line.dump() + "\n";
    metas_.push_back({s.id, s.dataset, s.recording, append_journal(text), text.size()});
    ++written_;
    ++new_sequences_;
  } else {
    const std::string line = j.dump() + "\n";
    put(spill_, line, staging_);
    metas_.push_back({s.id, s.dataset, s.recording, spill_size_, line.size()});
    spill_size_ += line.size();
  }
  add_stats(s.dataset, s.recording, st, s.n_frames > 0);
}

DatasetWriter::RecordingInfo& DatasetWriter::recording_for(StreamId stream) {
  if (!live_) return recordings_[{0, stream}];
  if (const auto it = stream_key_.find(stream); it == stream_key_.end()) live_stream_info(stream, StreamInfo{});
  return recordings_[stream_key_.at(stream)];
}

void DatasetWriter::process(const Envelope& in, Emitter& out) {
  try {
    process_message(in, out);
  } catch (const OutputError& e) {
    // Something already accepted could not be written: the dataset would be incomplete, so it is
    // not published (finish), and the run fails.
    if (failure_.empty()) failure_ = fmt::format("{}: {}", type(), e.what());
    throw;
  }
}

void DatasetWriter::process_message(const Envelope& in, Emitter&) {
  if (live_) open_live();
  switch (in.type()) {
    case MsgType::kStreamInfo: {
      const auto* s = in.get<StreamInfo>();
      if (live_) {
        live_stream_info(in.header.stream, *s);
        break;
      }
      auto& r = recordings_[{0, in.header.stream}];
      r.dataset = s->dataset;
      r.recording = s->recording;
      r.source = s->source;
      break;
    }
    case MsgType::kSequence:
      if (!live_) ensure_staging();
      write_sequence(*in.get<Sequence>());
      break;
    case MsgType::kDiscard: {
      if (!live_) ensure_staging();
      const auto* d = in.get<Discard>();
      const RecordingInfo& r = recording_for(in.header.stream);
      const std::string action = to_string(d->event.action);
      if (live_) {
        if (earlier_discards_.count(discard_key(r.dataset, r.recording, d->event.key, action, d->event.t_event))) {
          ++other_duplicates_;
          break;
        }
        const ordered_json line = {{"type", "discard"},
                           {"dataset", r.dataset},
                           {"recording", r.recording},
                           {"key", d->event.key},
                           {"action", action},
                           {"t_event_ns", d->event.t_event},
                           {"window_start_ns", d->event.window_start == kNoTime ? ordered_json(nullptr) : ordered_json(d->event.window_start)},
                           {"stage", d->stage},
                           {"reason", d->reason}};
        const std::string text = line.dump() + "\n";
        discard_lines_.emplace_back(append_journal(text), text.size());
      } else {
        discard_rows_.push_back(discard_row(r.dataset, r.recording, d->event.key, action, d->event.t_event, d->stage,
                                            d->reason, d->event.window_start));
      }
      count_discard(r.dataset, d->reason);
      break;
    }
    case MsgType::kError: {
      const ErrorReport& e = *in.get<ErrorReport>();
      if (live_) {
        if (earlier_errors_.count(error_key(e.node, e.where, e.message))) {
          ++other_duplicates_;
          break;
        }
        append_journal(error_line(e));
      }
      ++error_count_;
      if (errors_.size() < 1000) errors_.push_back(e);
      if (e.fatal && failure_.empty()) failure_ = fmt::format("{} {}: {}", e.node, e.where, e.message);
      break;
    }
    case MsgType::kEndOfStream: {
      const auto& counters = in.get<EndOfStream>()->counters;
      auto& r = recording_for(in.header.stream);
      if (live_) {
        if (r.ended_earlier) {  // a replay of a recording an earlier session finished: its counters are in
          ++other_duplicates_;
          break;
        }
        const RecKey key = stream_key_.at(in.header.stream);
        ordered_json c = ordered_json::object();
        for (const auto& [k, v] : counters) c[k] = v;
        append_journal(ordered_json{{"type", "end"}, {"session", key.first}, {"stream", key.second}, {"dataset", r.dataset},
                            {"recording", r.recording}, {"counters", c}}
                           .dump() + "\n");
      }
      for (const auto& [k, v] : counters) r.counters[k] += v;
      r.ended = true;
      break;
    }
    default:
      break;
  }
  if (live_) maybe_rewrite();
}

std::string DatasetWriter::read_line_at(std::uint64_t offset, std::uint64_t length) const {
  const int fd = live_ ? journal_fd_ : ::fileno(spill_);
  std::string buf(length, '\0');
  std::size_t done = 0;
  while (done < length) {
    const ssize_t n = ::pread(fd, buf.data() + done, length - done, static_cast<off_t>(offset + done));
    if (n < 0 && errno == EINTR) continue;
    if (n <= 0) throw std::runtime_error((live_ ? journal_of(out_) : staging_) + ": cannot read back the index entries");
    done += static_cast<std::size_t>(n);
  }
  return buf;
}

void DatasetWriter::write_index(const std::map<std::string, std::map<std::string, std::string>>& split) {
  // index.json, streamed: the sequences come back from the spill file (or journal) in id order.
  AtomicStream idx((fs::path(dir_) / "index.json").string());
  ordered_json layout = ordered_json::object();
  for (const auto& c : kConditionSlices) layout[c.name] = {c.begin, c.end};
  idx.write(fmt::format("{{\"format\":\"primereach-dataset\",\"version\":1,\"fps\":20,\"frame\":{},"
                        "\"split_seed\":{},\"train_fraction\":{},\"conditions_layout\":{},\n\"sequences\":[\n",
                        ordered_json("metres, Y up; per sequence 'frame' says world or canonical (then 'canonical_transform' maps "
                             "world p to qrot(q0, p - (ox, floor, oz))); joints/<id>.npy are frames s..e, context/<id>.npy "
                             "frames s-1 and e+1")
                            .dump(),
                        seed_, ordered_json(train_fraction_).dump(), layout.dump()));
  for (auto& [ds, d] : stats_) d.duration = d.gap = d.body = d.hand = Running{};
  index_entries_ = 0;
  auto add_entry = [&](ordered_json j) {
    if (live_) j.erase("type");
    const std::string ds = j.at("dataset").get<std::string>(), rec = j.at("recording").get<std::string>();
    for (const std::string& key : {ds, std::string("all")}) {
      DatasetStats& d = stats_[key];
      d.gap.add(j.at("prime_gap_s").get<double>());
      if (j.at("has_motion").get<bool>()) {
        d.duration.add(j.at("duration_s").get<double>());
        d.body.add(j.at("body_movement_m").get<double>());
        d.hand.add(j.at("hand_movement_m").get<double>());
      }
    }
    j["split"] = side_of(split, ds, rec);
    idx.write((index_entries_++ ? ",\n" : "") + j.dump());
  };
  if (!merged_units_.empty()) {
    // The units' entries, each unit's array read one element at a time, merged by id.
    class UnitEntries : public SortedRun {
     public:
      explicit UnitEntries(const std::string& path) : stream_(path, "sequences") {}
      bool next(std::string& key, std::string& item) override {
        std::size_t line = 0;
        if (!stream_.next(item, line)) return false;
        key = ordered_json::parse(item).at("id").get<std::string>();
        return true;
      }
     private:
      JsonArrayStream stream_;
    };
    std::vector<PendingRun> runs;
    for (const auto& u : merged_units_)
      if (!u.first_id.empty())
        runs.push_back({u.first_id, [path = u.index_path] { return std::make_unique<UnitEntries>(path); }});
    std::string previous;
    merge_sorted_runs(std::move(runs), [&](const std::string& id, std::string& item) {
      if (index_entries_ && id == previous) throw std::runtime_error(fmt::format("merge: sequence {} is in two units", id));
      previous = id;
      add_entry(ordered_json::parse(item));
    });
  } else {
    std::sort(metas_.begin(), metas_.end(), [](const Meta& a, const Meta& b) { return a.id < b.id; });
    if (spill_) std::fflush(spill_);
    for (const Meta& m : metas_) add_entry(ordered_json::parse(read_line_at(m.offset, m.length)));
  }
  if (index_entries_) idx.write("\n");
  // Recordings by (dataset, recording), whatever order the streams came in (a stable sort keeps
  // two streams of one recording in stream order).
  std::vector<const RecordingInfo*> ordered;
  for (const auto& [key, r] : recordings_) ordered.push_back(&r);
  std::stable_sort(ordered.begin(), ordered.end(), [](const RecordingInfo* a, const RecordingInfo* b) {
    return std::tie(a->dataset, a->recording) < std::tie(b->dataset, b->recording);
  });
  ordered_json recs = ordered_json::array();
  for (const RecordingInfo* rp : ordered) {
    const RecordingInfo& r = *rp;
    ordered_json c = ordered_json::object();
    for (const auto& [k, v] : r.counters) c[k] = v;
    recs.push_back({{"dataset", r.dataset}, {"recording", r.recording}, {"source", r.source},
                    {"split", side_of(split, r.dataset, r.recording)}, {"complete", r.ended}, {"counters", c}});
  }
  ordered_json disc = ordered_json::object();
  for (const auto& [k, v] : discarded_) disc[k] = v;
  ordered_json disc_ds = ordered_json::object();
  for (const auto& [ds, m] : discarded_by_dataset_) {
    ordered_json d = ordered_json::object();
    for (const auto& [k, v] : m) d[k] = v;
    disc_ds[ds] = d;
  }
  // Errors sorted too, so they do not depend on which stream reported first.
  std::vector<const ErrorReport*> sorted_errors;
  for (const auto& e : errors_) sorted_errors.push_back(&e);
  std::sort(sorted_errors.begin(), sorted_errors.end(), [](const ErrorReport* a, const ErrorReport* b) {
    return std::tie(a->where, a->node, a->message) < std::tie(b->where, b->node, b->message);
  });
  ordered_json errs = ordered_json::array();
  for (const auto* e : sorted_errors) errs.push_back({{"node", e->node}, {"where", e->where}, {"message", e->message}});
  idx.write(fmt::format("],\n\"discarded\":{},\n\"discarded_by_dataset\":{},\n\"recordings\":{},\n\"error_count\":{},"
                        "\n\"errors\":{}\n}}\n",
                        disc.dump(), disc_ds.dump(), recs.dump(), error_count_, errs.dump()));
  idx.commit();
}

void DatasetWriter::write_outputs() {
  // Splits by recording, per dataset.
  std::map<std::string, std::vector<std::string>> by_dataset;
  for (const auto& [key, r] : recordings_) by_dataset[r.dataset].push_back(r.recording);
  std::map<std::string, std::map<std::string, std::string>> split;
  for (auto& [ds, ids] : by_dataset) split[ds] = split_recordings(ids, seed_, train_fraction_);

  write_index(split);

  // Table 1: mean ± std per dataset.
  ordered_json stats = ordered_json::object();
  table_ = "| Dataset | #P&R seq. | train/test | Sequence duration (s) | Prime gap (s) | Body movement (m) | Hand movement (m) | no motion | discarded |\n"
           "|---|---|---|---|---|---|---|---|---|\n";
  auto cell = [](const Running& m) { return m.n ? fmt::format("{:.2f} ± {:.2f}", m.mean, m.std()) : std::string("--"); };
  auto js = [](const Running& m) { return ordered_json{{"mean", m.mean}, {"std", m.std()}, {"n", m.n}}; };
  std::vector<std::string> names;
  for (const auto& [ds, a] : stats_) if (ds != "all") names.push_back(ds);
  for (const auto& [ds, m] : discarded_by_dataset_) if (!stats_.count(ds)) names.push_back(ds);
  std::sort(names.begin(), names.end());
  names.push_back("all");
  for (const auto& ds : names) {
    const DatasetStats a = stats_.count(ds) ? stats_.at(ds) : DatasetStats{};
    std::int64_t nd = 0;
    if (ds == "all") for (const auto& [k, v] : discarded_) nd += v;
    else if (discarded_by_dataset_.count(ds)) for (const auto& [k, v] : discarded_by_dataset_.at(ds)) nd += v;
    std::size_t train = 0, test = 0;
    for (const auto& [key, n] : a.per_recording) {
      const auto slash = key.find('/');
      (side_of(split, key.substr(0, slash), key.substr(slash + 1)) == "train" ? train : test) += n;
    }
    stats[ds] = {{"sequences", a.sequences}, {"train", train}, {"test", test}, {"no_motion", a.no_motion},
                 {"discarded", nd}, {"duration_s", js(a.duration)}, {"prime_gap_s", js(a.gap)},
                 {"body_movement_m", js(a.body)}, {"hand_movement_m", js(a.hand)}};
    table_ += fmt::format("| {} | {} | {}/{} | {} | {} | {} | {} | {} | {} |\n", ds, a.sequences, train, test,
                          cell(a.duration), cell(a.gap), cell(a.body), cell(a.hand), a.no_motion, nd);
  }
  ordered_json stats_doc = {{"definition", "mean ± population std over sequences (curation.md §9); duration = (e − s)/20 s, "
                                   "prime gap = t_e − t_p, movements = max displacement from the first frame"},
                    {"datasets", stats}};
  write_file_atomic((fs::path(dir_) / "stats.json").string(), stats_doc.dump(1) + "\n");

  // Mean/Std of the features over the train split (all sequences if no train split has any).
  motion::FeatureStats train, all_rows;
  for (const auto& [key, st] : feature_stats_) {
    const auto slash = key.find('/');
    all_rows.merge(st);
    if (side_of(split, key.substr(0, slash), key.substr(slash + 1)) == "train") train.merge(st);
  }
  const motion::FeatureStats& used = train.rows() > 0 ? train : all_rows;
  if (used.rows() > 0) {
    const auto m = used.mean(), sd = used.std_grouped();
    const std::vector<float> mf(m.begin(), m.end()), sf(sd.begin(), sd.end());
    write_npy_f32((fs::path(dir_) / "Mean.npy").string(), {mf.size()}, mf.data());
    write_npy_f32((fs::path(dir_) / "Std.npy").string(), {sf.size()}, sf.data());
    write_file_atomic((fs::path(dir_) / "mean_std.json").string(),
                      ordered_json{{"split", train.rows() > 0 ? "train" : "all"}, {"rows", used.rows()},
                           {"std", "population std per dimension, then averaged within each of the 7 slices (HumanML3D)"}}
                              .dump(1) + "\n");
  }

  // The exact per-recording feature statistics, for a later merge of shards (merge_unit).
  if (save_feature_stats_) {
    ordered_json fsj = ordered_json::object();
    for (const auto& [key, st] : feature_stats_) fsj[key] = {{"rows", st.rows()}, {"mean", st.mean()}, {"m2", st.m2()}};
    write_file_atomic((fs::path(dir_) / "feature_stats.json").string(), fsj.dump() + "\n");
  }

  // Live: discarded.csv from the journal's discard lines, sorted as offline.
  if (live_) {
    AtomicStream csv((fs::path(dir_) / "discarded.csv").string());
    csv.write(kDiscardedHeader);
    std::vector<std::string> rows;
    for (const auto& [offset, length] : discard_lines_) {
      const ordered_json d = ordered_json::parse(read_line_at(offset, length));
      const TimeNs ws = d.at("window_start_ns").is_null() ? kNoTime : d.at("window_start_ns").get<TimeNs>();
      auto str = [&](const char* k) { return d.at(k).get<std::string>(); };
      rows.push_back(discard_row(str("dataset"), str("recording"), str("key"), str("action"),
                                 d.at("t_event_ns").get<TimeNs>(), str("stage"), str("reason"), ws));
    }
    std::sort(rows.begin(), rows.end());
    for (const auto& r : rows) csv.write(r);
    csv.commit();
  }
}

void DatasetWriter::finish(Emitter&) {
  if (live_) {
    open_live();
    rewrite();
    finished_ = true;
    if (print_) std::cout << table_ << std::flush;
    spdlog::info("dataset_writer: live: {} sequences written to {} this session ({} in the dataset), {} skipped as "
                 "duplicates (and {} other messages already journaled), {} index rewrites",
                 written_, out_, metas_.size(), duplicates_, other_duplicates_, rewrites_);
    return;
  }
  if (!failure_.empty()) {
    // The run failed: nothing is published, an earlier `out` stays as it was.
    if (spill_) std::fclose(spill_);
    if (discarded_csv_) std::fclose(discarded_csv_);
    spill_ = discarded_csv_ = nullptr;
    std::error_code ec;
    if (staged_) fs::remove_all(staging_, ec);
    staged_ = false;
    finished_ = true;
    spdlog::error("dataset_writer: the run failed, so {} was not written (earlier contents, if any, are untouched); "
                  "first fatal error: {}",
                  out_, failure_);
    return;
  }
  ensure_staging();
  write_outputs();
  std::fclose(spill_);
  spill_ = nullptr;
  fs::remove(fs::path(staging_) / ".index-entries.jsonl");
  // Rows sorted (dataset, recording, key, ...), so the file does not depend on arrival order; a
  // merge reads the units' sorted files back in order.
  if (!merged_units_.empty()) {
    class UnitRows : public SortedRun {
     public:
      explicit UnitRows(const std::string& path) : in_(path) { std::getline(in_, row_); }  // the header
      bool next(std::string& key, std::string& item) override {
        if (!std::getline(in_, row_)) return false;
        key = item = row_ + "\n";
        return true;
      }
     private:
      std::ifstream in_;
      std::string row_;
    };
    std::vector<PendingRun> runs;
    for (const auto& u : merged_units_)
      if (!u.first_row.empty())
        runs.push_back({u.first_row, [path = u.csv_path] { return std::make_unique<UnitRows>(path); }});
    merge_sorted_runs(std::move(runs), [&](const std::string&, std::string& row) { put(discarded_csv_, row, staging_); });
  }
  std::sort(discard_rows_.begin(), discard_rows_.end());
  for (const auto& r : discard_rows_) put(discarded_csv_, r, staging_);
  if (std::fclose(discarded_csv_) != 0) throw OutputError(staging_ + "/discarded.csv: close failed");
  discarded_csv_ = nullptr;
  replace_folder(staging_, out_);
  finished_ = true;
  if (print_) std::cout << table_ << std::flush;
  spdlog::info("dataset_writer: {} sequences written to {}", index_entries_, out_);
}

// ---- Merging curated units (primereach merge) ----------------------------------------------------

void DatasetWriter::merge_unit(const std::string& unit) {
  if (live_) throw ConfigError("dataset_writer: merge_unit works offline only");
  ensure_staging();
  const std::string index_path = (fs::path(unit) / "index.json").string();
  std::ifstream in(index_path);
  if (!in) throw std::runtime_error(index_path + ": cannot read");
  const ordered_json index = ordered_json::parse(in);  // one recording's: the unit's size, not the dataset's
  MergedUnit merged{index_path, (fs::path(unit) / "discarded.csv").string(), {}, {}};
  // Sequences: their files as they are (byte copies); the entries are read again at finish.
  for (const ordered_json& j : index.at("sequences")) {
    const std::string id = j.at("id").get<std::string>();
    if (merged.first_id.empty() || id < merged.first_id) merged.first_id = id;
    for (const char* kind : kSubfolders) {
      if (!j.contains(kind)) continue;
      const std::string rel = j.at(kind).get<std::string>();
      fs::copy_file(fs::path(unit) / rel, fs::path(staging_) / rel, fs::copy_options::overwrite_existing);
    }
    add_stats(j.at("dataset").get<std::string>(), j.at("recording").get<std::string>(), SequenceStats{},
              j.at("has_motion").get<bool>());
  }
  for (const auto& r : index.at("recordings")) {
    RecordingInfo& info = recordings_[{0, next_merged_stream_++}];
    info.dataset = r.at("dataset").get<std::string>();
    info.recording = r.at("recording").get<std::string>();
    info.source = r.at("source").get<std::string>();
    info.ended = r.at("complete").get<bool>();
    for (const auto& [k, v] : r.at("counters").items()) info.counters[k] = v.get<std::int64_t>();
  }
  for (const auto& e : index.at("errors"))
    errors_.push_back({e.at("node").get<std::string>(), e.at("where").get<std::string>(),
                       e.at("message").get<std::string>(), false});
  error_count_ += index.at("error_count").get<std::int64_t>();
  // Discards: counted by dataset and reason here; the rows are read again at finish.
  for (const auto& [ds, reasons] : index.at("discarded_by_dataset").items())
    for (const auto& [reason, n] : reasons.items())
      for (std::int64_t k = 0; k < n.get<std::int64_t>(); ++k) count_discard(ds, reason);
  std::ifstream csv(merged.csv_path);
  if (!csv) throw std::runtime_error(merged.csv_path + ": cannot read");
  std::string header;
  std::getline(csv, header);
  if (std::getline(csv, merged.first_row)) merged.first_row += "\n";  // rows are sorted: the first is the least
  merged_units_.push_back(std::move(merged));
  // Feature statistics: the exact state the unit's run accumulated.
  const std::string fs_path = (fs::path(unit) / "feature_stats.json").string();
  if (fs::exists(fs_path)) {
    std::ifstream f(fs_path);
    const ordered_json states = ordered_json::parse(f);  // kept: items() of a temporary would dangle
    for (const auto& [key, st] : states.items())
      feature_stats_[key].merge(motion::FeatureStats::from_state(st.at("rows").get<std::size_t>(),
                                                                 st.at("mean").get<std::vector<double>>(),
                                                                 st.at("m2").get<std::vector<double>>()));
  }
}

// ---- Live mode -------------------------------------------------------------------------------

void DatasetWriter::open_live() {
  if (staged_) return;
  for (const char* sub : kSubfolders) fs::create_directories(fs::path(out_) / sub);
  const std::string path = journal_of(out_);
  journal_fd_ = ::open(path.c_str(), O_RDWR | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (journal_fd_ < 0) throw OutputError(fmt::format("{}: cannot open ({})", path, std::strerror(errno)));
  // One writer per journal; the lock goes with the process, so a killed session does not hold it.
  if (::flock(journal_fd_, LOCK_EX | LOCK_NB) != 0) {
    const int err = errno;
    ::close(journal_fd_);
    journal_fd_ = -1;
    throw std::runtime_error(fmt::format("{}: in use by another live dataset_writer ({})", path, std::strerror(err)));
  }
  replay_journal();
  sync_path(out_);  // the journal's own directory entry
  staged_ = true;
  last_rewrite_ = std::chrono::steady_clock::now();
  // An interrupted session may have journaled more than its last index.json shows.
  if (journal_size_ > 0) rewrite();
}

void DatasetWriter::replay_journal() {
  const std::string path = journal_of(out_);
  std::ifstream in(path, std::ios::binary);
  if (!in) throw std::runtime_error(path + ": cannot read");
  std::string line;
  std::uint64_t offset = 0;
  std::size_t lineno = 0, bad = 0, lines = 0;
  while (std::getline(in, line)) {
    ++lineno;
    if (in.eof()) {  // no '\n': a write cut short by a kill; that message never completed
      spdlog::warn("dataset_writer: {}:{}: incomplete last line ({} bytes, no newline) truncated away", path, lineno,
                   line.size());
      if (::ftruncate(journal_fd_, static_cast<off_t>(offset)) != 0 || ::fsync(journal_fd_) != 0)
        throw OutputError(fmt::format("{}: cannot truncate ({})", path, std::strerror(errno)));
      break;
    }
    try {
      replay_line(line, offset);
      ++lines;
    } catch (const std::exception& e) {
      ++bad;
      const std::string where = fmt::format("{}:{}", path, lineno);
      spdlog::error("dataset_writer: {}: unreadable journal line skipped: {}", where, e.what());
      ++error_count_;
      if (errors_.size() < 1000) errors_.push_back({type(), where, std::string("unreadable journal line skipped: ") + e.what(), false});
    }
    offset += line.size() + 1;
  }
  journal_size_ = offset;
  ++session_;  // one past the largest session journaled
  if (lines > 0)
    spdlog::info("dataset_writer: {}: continuing session {} after {} journal lines ({} sequences)", path, session_, lines,
                 metas_.size());
  remove_leftovers(bad == 0);
}

void DatasetWriter::replay_line(const std::string& line, std::uint64_t offset) {
  const ordered_json j = ordered_json::parse(line);
  if (!j.is_object()) throw std::runtime_error("not a JSON object");
  const std::string kind = j.at("type").get<std::string>();
  // Every field is read (and may throw) before any state changes, so a bad line leaves no trace.
  if (kind == "sequence") {
    const std::string id = j.at("id").get<std::string>(), ds = j.at("dataset").get<std::string>(),
                      rec = j.at("recording").get<std::string>();
    if (ids_.count(id)) throw std::runtime_error("sequence " + id + " journaled twice");
    SequenceStats st;
    st.prime_gap_s = j.at("prime_gap_s").get<double>();
    const bool motion = j.at("has_motion").get<bool>();
    if (motion) {
      st.duration_s = j.at("duration_s").get<double>();
      st.body_movement_m = j.at("body_movement_m").get<double>();
      st.hand_movement_m = j.at("hand_movement_m").get<double>();
    }
    NpyArray f;
    if (j.contains("features")) {  // Mean/Std: the rows come back from the (float32) file
      const std::string file = (fs::path(out_) / j.at("features").get<std::string>()).string();
      f = read_npy(file);
      if (f.shape.size() != 2 || f.shape[1] != static_cast<std::size_t>(motion::kFeatureDim))
        throw DataError(file, "features: expected (N, 263)");
    }
    if (!f.data.empty())
      feature_stats_[ds + "/" + rec].add(Eigen::Map<const motion::Features>(
          f.data.data(), static_cast<Eigen::Index>(f.shape[0]), motion::kFeatureDim));
    metas_.push_back({id, ds, rec, offset, line.size() + 1});
    ids_.emplace(id, true);
    add_stats(ds, rec, st, motion);
  } else if (kind == "discard") {
    const std::string ds = j.at("dataset").get<std::string>(), rec = j.at("recording").get<std::string>(),
                      key = j.at("key").get<std::string>(), action = j.at("action").get<std::string>(),
                      reason = j.at("reason").get<std::string>();
    const TimeNs t = j.at("t_event_ns").get<TimeNs>();
    // Read again for discarded.csv at each rewrite, so checked now.
    if (!j.at("window_start_ns").is_null()) (void)j.at("window_start_ns").get<TimeNs>();
    (void)j.at("stage").get<std::string>();
    earlier_discards_.insert(discard_key(ds, rec, key, action, t));
    discard_lines_.emplace_back(offset, line.size() + 1);
    count_discard(ds, reason);
  } else if (kind == "error") {
    ErrorReport e{j.at("node").get<std::string>(), j.at("where").get<std::string>(), j.at("message").get<std::string>(), false};
    earlier_errors_.insert(error_key(e.node, e.where, e.message));
    ++error_count_;
    if (errors_.size() < 1000) errors_.push_back(std::move(e));
  } else if (kind == "recording") {
    const RecKey key{j.at("session").get<std::uint64_t>(), j.at("stream").get<std::uint64_t>()};
    const std::string ds = j.at("dataset").get<std::string>(), rec = j.at("recording").get<std::string>(),
                      source = j.at("source").get<std::string>();
    RecordingInfo& r = recordings_[key];
    if (r.journaled) {  // renamed by a later StreamInfo on the same stream, as offline overwrites it
      const auto old = by_name_.find({r.dataset, r.recording});
      if (old != by_name_.end() && old->second == key) by_name_.erase(old);
    }
    r.dataset = ds;
    r.recording = rec;
    r.source = source;
    r.journaled = true;
    by_name_.emplace(std::make_pair(ds, rec), key);
    session_ = std::max(session_, key.first);
  } else if (kind == "end") {
    const RecKey key{j.at("session").get<std::uint64_t>(), j.at("stream").get<std::uint64_t>()};
    const auto counters = j.at("counters").get<std::map<std::string, std::int64_t>>();
    const auto it = recordings_.find(key);
    if (it == recordings_.end())
      throw std::runtime_error(fmt::format("end of recording (session {}, stream {}) before its recording line", key.first, key.second));
    for (const auto& [k, v] : counters) it->second.counters[k] += v;
    it->second.ended = it->second.ended_earlier = true;
  } else {
    throw std::runtime_error("unknown type '" + kind + "'");
  }
}

void DatasetWriter::remove_leftovers(bool orphans) {
  // Temp files of writes a kill cut short; and, when the journal is fully readable, .npy files of
  // sequences whose journal line was never written (they are in no index, and come again whole).
  std::size_t temps = 0, orphaned = 0;
  auto is_temp = [](const fs::path& p) { return p.filename().string().find(".tmp-") != std::string::npos; };
  for (const auto& e : fs::directory_iterator(out_))
    if (e.is_regular_file() && is_temp(e.path())) temps += fs::remove(e.path());
  for (const char* sub : kSubfolders)
    for (const auto& e : fs::directory_iterator(fs::path(out_) / sub)) {
      if (!e.is_regular_file()) continue;
      if (is_temp(e.path())) temps += fs::remove(e.path());
      else if (orphans && e.path().extension() == ".npy" && !ids_.count(e.path().stem().string()))
        orphaned += fs::remove(e.path());
    }
  if (temps || orphaned)
    spdlog::info("dataset_writer: {}: removed {} temp files and {} files of sequences never journaled", out_, temps,
                 orphaned);
  else if (!orphans)
    spdlog::warn("dataset_writer: {}: the journal has unreadable lines, so files not in it are kept", out_);
}

std::uint64_t DatasetWriter::append_journal(const std::string& text) {
  // One write of the whole line ('\n' last), then fsync: the line is complete on disk or, cut by a
  // kill, lacks its '\n' and is dropped at the next open.
  const std::uint64_t at = journal_size_;
  std::size_t done = 0;
  while (done < text.size()) {
    const ssize_t n = ::write(journal_fd_, text.data() + done, text.size() - done);
    if (n < 0) {
      if (errno == EINTR) continue;
      const int err = errno;
      if (::ftruncate(journal_fd_, static_cast<off_t>(at)) != 0) {}  // no half line for the next append to follow
      throw OutputError(fmt::format("{}: append failed ({})", journal_of(out_), std::strerror(err)));
    }
    done += static_cast<std::size_t>(n);
  }
  if (::fsync(journal_fd_) != 0)
    throw OutputError(fmt::format("{}: fsync failed ({})", journal_of(out_), std::strerror(errno)));
  journal_size_ += text.size();
  dirty_ = true;
  return at;
}

void DatasetWriter::live_stream_info(StreamId stream, const StreamInfo& s) {
  const auto name = std::make_pair(s.dataset, s.recording);
  const RecKey own{session_, stream};
  if (const auto it = by_name_.find(name); it != by_name_.end() && it->second != own) {
    // The same recording as an earlier session's or another stream's: one entry per recording.
    stream_key_[stream] = it->second;
    return;
  }
  stream_key_[stream] = own;
  RecordingInfo& r = recordings_[own];
  if (r.journaled && r.dataset == s.dataset && r.recording == s.recording && r.source == s.source) return;
  if (r.journaled) {  // a stream that says it is another recording now: renamed, as offline does
    const auto old = by_name_.find({r.dataset, r.recording});
    if (old != by_name_.end() && old->second == own) by_name_.erase(old);
  }
  append_journal(ordered_json{{"type", "recording"}, {"session", own.first}, {"stream", own.second}, {"dataset", s.dataset},
                      {"recording", s.recording}, {"source", s.source}}
                     .dump() + "\n");
  r.dataset = s.dataset;
  r.recording = s.recording;
  r.source = s.source;
  r.journaled = true;
  by_name_.emplace(name, own);
}

void DatasetWriter::maybe_rewrite() {
  if (!dirty_) return;
  const bool by_count = index_every_ > 0 && new_sequences_ >= index_every_;
  const bool by_time = index_interval_s_ > 0 &&
                       std::chrono::duration<double>(std::chrono::steady_clock::now() - last_rewrite_).count() >= index_interval_s_;
  if (by_count || by_time) rewrite();
}

void DatasetWriter::rewrite() {
  write_outputs();
  dirty_ = false;
  new_sequences_ = 0;
  last_rewrite_ = std::chrono::steady_clock::now();
  ++rewrites_;
}

}  // namespace pr
