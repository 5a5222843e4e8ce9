#include "nodes/dataset_writer.hpp"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <cmath>
#include <filesystem>
#include <fmt/format.h>
#include <iostream>
#include <nlohmann/json.hpp>
#include <random>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include "nodes/io/atomic_file.hpp"
#include "nodes/feature_encoder.hpp"
#include "nodes/io/npy.hpp"

namespace fs = std::filesystem;
using json = nlohmann::ordered_json;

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

json vec(const Vec3& v) { return json::array({v.x(), v.y(), v.z()}); }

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
  if (!f) throw std::runtime_error(fmt::format("{}: cannot open ({})", path, std::strerror(errno)));
  return f;
}

void put(std::FILE* f, std::string_view text, const std::string& path) {
  if (std::fwrite(text.data(), 1, text.size(), f) != text.size())
    throw std::runtime_error(fmt::format("{}: write failed ({})", path, std::strerror(errno)));
}

}  // namespace

DatasetWriter::DatasetWriter(const Params& p)
    : out_(p.required("out")),
      seed_(static_cast<std::uint64_t>(p.integer("split_seed", 0))),
      train_fraction_(p.real("train_fraction", 0.7)),
      print_(p.flag("print", true)) {
  if (train_fraction_ < 0 || train_fraction_ > 1) throw ConfigError("dataset_writer: train_fraction must be in [0, 1]");
  while (out_.size() > 1 && out_.back() == '/') out_.pop_back();
  staging_ = staging_folder_for(out_);
  p.check_all_used(type());
}

DatasetWriter::~DatasetWriter() {
  if (spill_) std::fclose(spill_);
  if (discarded_csv_) std::fclose(discarded_csv_);
  // A run that never finished leaves no half-written dataset behind.
  if (staged_ && !finished_) {
    std::error_code ec;
    fs::remove_all(staging_, ec);
  }
}

void DatasetWriter::ensure_staging() {
  if (staged_) return;
  std::error_code ec;
  fs::remove_all(staging_, ec);
  fs::create_directories(fs::path(staging_) / "joints");
  fs::create_directories(fs::path(staging_) / "context");
  fs::create_directories(fs::path(staging_) / "features");
  fs::create_directories(fs::path(staging_) / "conditions");
  fs::create_directories(fs::path(staging_) / "gaze");
  spill_ = open_or_throw((fs::path(staging_) / ".index-entries.jsonl").string(), "w+b");
  discarded_csv_ = open_or_throw((fs::path(staging_) / "discarded.csv").string(), "wb");
  put(discarded_csv_, "dataset,recording,key,action,t_event_s,stage,reason,window_start_s\n", staging_);
  staged_ = true;
}

void DatasetWriter::write_sequence(const Sequence& s) {
  if (!ids_.insert(s.id).second) {
    ++error_count_;
    errors_.push_back({type(), s.id, "duplicate sequence id; second one skipped", false});
    spdlog::error("dataset_writer: duplicate sequence id {}", s.id);
    return;
  }
  const SequenceStats st = sequence_stats(s);
  if (s.n_frames > 0) {
    const std::size_t n = static_cast<std::size_t>(s.n_frames);
    auto main = frames_f32(s.joints, 1, n + 1);
    write_npy_f32((fs::path(staging_) / "joints" / (s.id + ".npy")).string(), {n, kBodyJoints, 3}, main.data());
    std::vector<BodyPose> ctx = {s.joints.front(), s.joints.back()};
    auto c = frames_f32(ctx, 0, 2);
    write_npy_f32((fs::path(staging_) / "context" / (s.id + ".npy")).string(), {2, kBodyJoints, 3}, c.data());
    if (s.gaze.size() == n * 3) {
      std::vector<float> g(s.gaze.begin(), s.gaze.end());
      write_npy_f32((fs::path(staging_) / "gaze" / (s.id + ".npy")).string(), {n, 3}, g.data());
    }
  }
  if (s.canonical && !s.features.empty()) {
    const std::size_t n = s.features.size() / motion::kFeatureDim;
    std::vector<float> f(s.features.begin(), s.features.end()), c(s.conditions.begin(), s.conditions.end());
    write_npy_f32((fs::path(staging_) / "features" / (s.id + ".npy")).string(), {n, motion::kFeatureDim}, f.data());
    write_npy_f32((fs::path(staging_) / "conditions" / (s.id + ".npy")).string(), {c.size()}, c.data());
    motion::Features rows = Eigen::Map<const motion::Features>(s.features.data(), static_cast<Eigen::Index>(n), motion::kFeatureDim);
    feature_stats_[s.dataset + "/" + s.recording].add(rows);
  }
  json t = {{"center", vec(s.event.target.center)}};
  if (s.event.target.has_box) {
    t["min"] = vec(s.event.target.min);
    t["max"] = vec(s.event.target.max);
  }
  json j = {{"id", s.id},
            {"dataset", s.dataset},
            {"recording", s.recording},
            {"object", s.event.object},
            {"object_uid", s.event.object_uid},
            {"action", to_string(s.event.action)},
            {"event_source", s.event.source},
            {"t_event", ns_to_s(s.event.t_event)},
            {"t_prime", ns_to_s(s.t_prime)},
            {"window_start", s.event.window_start == kNoTime ? json(nullptr) : json(ns_to_s(s.event.window_start))},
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
  const std::string line = j.dump() + "\n";
  put(spill_, line, staging_);
  metas_.push_back({s.id, s.dataset, s.recording, spill_size_, line.size()});
  spill_size_ += line.size();
  for (const std::string& key : {s.dataset, std::string("all")}) {
    DatasetStats& d = stats_[key];
    ++d.sequences;
    ++d.per_recording[s.dataset + "/" + s.recording];
    d.gap.add(st.prime_gap_s);
    if (s.n_frames > 0) {
      d.duration.add(st.duration_s);
      d.body.add(st.body_movement_m);
      d.hand.add(st.hand_movement_m);
    } else {
      ++d.no_motion;
    }
  }
}

void DatasetWriter::process(const Envelope& in, Emitter&) {
  switch (in.type()) {
    case MsgType::kStreamInfo: {
      const auto* s = in.get<StreamInfo>();
      auto& r = recordings_[in.header.stream];
      r.dataset = s->dataset;
      r.recording = s->recording;
      r.source = s->source;
      return;
    }
    case MsgType::kSequence:
      ensure_staging();
      write_sequence(*in.get<Sequence>());
      return;
    case MsgType::kDiscard: {
      ensure_staging();
      const auto* d = in.get<Discard>();
      const auto& r = recordings_[in.header.stream];
      ++discarded_[d->reason];
      ++discarded_by_dataset_[r.dataset][d->reason];
      put(discarded_csv_,
          fmt::format("{},{},{},{},{:.6f},{},{},{}\n", csv_field(r.dataset), csv_field(r.recording), csv_field(d->event.key),
                      to_string(d->event.action), ns_to_s(d->event.t_event), csv_field(d->stage), csv_field(d->reason),
                      d->event.window_start == kNoTime ? "" : fmt::format("{:.6f}", ns_to_s(d->event.window_start))),
          staging_);
      return;
    }
    case MsgType::kError: {
      ++error_count_;
      if (errors_.size() < 1000) errors_.push_back(*in.get<ErrorReport>());
      return;
    }
    case MsgType::kEndOfStream: {
      auto& r = recordings_[in.header.stream];
      for (const auto& [k, v] : in.get<EndOfStream>()->counters) r.counters[k] += v;
      r.ended = true;
      return;
    }
    default:
      return;
  }
}

void DatasetWriter::finish(Emitter&) {
  ensure_staging();
  // Splits by recording, per dataset.
  std::map<std::string, std::vector<std::string>> by_dataset;
  for (const auto& [sid, r] : recordings_) by_dataset[r.dataset].push_back(r.recording);
  std::map<std::string, std::map<std::string, std::string>> split;
  for (auto& [ds, ids] : by_dataset) split[ds] = split_recordings(ids, seed_, train_fraction_);

  // index.json, streamed: the sequences come back from the spill file in id order.
  const std::string index_path = (fs::path(staging_) / "index.json").string();
  const std::string index_tmp = temp_name_for(index_path);
  std::FILE* idx = open_or_throw(index_tmp, "wb");
  try {
    json layout = json::object();
    for (const auto& c : kConditionSlices) layout[c.name] = {c.begin, c.end};
    put(idx, fmt::format("{{\"format\":\"primereach-dataset\",\"version\":1,\"fps\":20,\"frame\":{},"
                         "\"split_seed\":{},\"train_fraction\":{},\"conditions_layout\":{},\n\"sequences\":[\n",
                         json("metres, Y up; per sequence 'frame' says world or canonical (then 'canonical_transform' maps "
                              "world p to qrot(q0, p - (ox, floor, oz))); joints/<id>.npy are frames s..e, context/<id>.npy "
                              "frames s-1 and e+1")
                             .dump(),
                         seed_, json(train_fraction_).dump(), layout.dump()),
        index_tmp);
    std::sort(metas_.begin(), metas_.end(), [](const Meta& a, const Meta& b) { return a.id < b.id; });
    std::fflush(spill_);
    std::string buf;
    for (std::size_t i = 0; i < metas_.size(); ++i) {
      const Meta& m = metas_[i];
      buf.resize(m.length);
      if (std::fseek(spill_, static_cast<long>(m.offset), SEEK_SET) != 0 || std::fread(buf.data(), 1, m.length, spill_) != m.length)
        throw std::runtime_error(staging_ + ": cannot read back the index entries");
      json j = json::parse(buf);
      j["split"] = split[m.dataset][m.recording];
      put(idx, j.dump() + (i + 1 < metas_.size() ? ",\n" : "\n"), index_tmp);
    }
    json recs = json::array();
    for (const auto& [sid, r] : recordings_) {
      json c = json::object();
      for (const auto& [k, v] : r.counters) c[k] = v;
      recs.push_back({{"dataset", r.dataset}, {"recording", r.recording}, {"source", r.source},
                      {"split", split[r.dataset][r.recording]}, {"complete", r.ended}, {"counters", c}});
    }
    json disc = json::object();
    for (const auto& [k, v] : discarded_) disc[k] = v;
    json disc_ds = json::object();
    for (const auto& [ds, m] : discarded_by_dataset_) {
      json d = json::object();
      for (const auto& [k, v] : m) d[k] = v;
      disc_ds[ds] = d;
    }
    json errs = json::array();
    for (const auto& e : errors_) errs.push_back({{"node", e.node}, {"where", e.where}, {"message", e.message}});
    put(idx, fmt::format("],\n\"discarded\":{},\n\"discarded_by_dataset\":{},\n\"recordings\":{},\n\"error_count\":{},"
                         "\n\"errors\":{}\n}}\n",
                         disc.dump(), disc_ds.dump(), recs.dump(), error_count_, errs.dump()),
        index_tmp);
    if (std::fclose(idx) != 0) throw std::runtime_error(index_tmp + ": close failed");
    idx = nullptr;
  } catch (...) {
    if (idx) std::fclose(idx);
    std::remove(index_tmp.c_str());
    throw;
  }
  fs::rename(index_tmp, index_path);
  std::fclose(spill_);
  spill_ = nullptr;
  fs::remove(fs::path(staging_) / ".index-entries.jsonl");
  if (std::fclose(discarded_csv_) != 0) throw std::runtime_error(staging_ + "/discarded.csv: close failed");
  discarded_csv_ = nullptr;

  // Table 1: mean ± std per dataset.
  json stats = json::object();
  table_ = "| Dataset | #P&R seq. | train/test | Sequence duration (s) | Prime gap (s) | Body movement (m) | Hand movement (m) | no motion | discarded |\n"
           "|---|---|---|---|---|---|---|---|---|\n";
  auto cell = [](const Running& m) { return m.n ? fmt::format("{:.2f} ± {:.2f}", m.mean, m.std()) : std::string("--"); };
  auto js = [](const Running& m) { return json{{"mean", m.mean}, {"std", m.std()}, {"n", m.n}}; };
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
      (split[key.substr(0, slash)][key.substr(slash + 1)] == "train" ? train : test) += n;
    }
    stats[ds] = {{"sequences", a.sequences}, {"train", train}, {"test", test}, {"no_motion", a.no_motion},
                 {"discarded", nd}, {"duration_s", js(a.duration)}, {"prime_gap_s", js(a.gap)},
                 {"body_movement_m", js(a.body)}, {"hand_movement_m", js(a.hand)}};
    table_ += fmt::format("| {} | {} | {}/{} | {} | {} | {} | {} | {} | {} |\n", ds, a.sequences, train, test,
                          cell(a.duration), cell(a.gap), cell(a.body), cell(a.hand), a.no_motion, nd);
  }
  json stats_doc = {{"definition", "mean ± population std over sequences (curation.md §9); duration = (e − s)/20 s, "
                                   "prime gap = t_e − t_p, movements = max displacement from the first frame"},
                    {"datasets", stats}};
  write_file_atomic((fs::path(staging_) / "stats.json").string(), stats_doc.dump(1) + "\n");

  // Mean/Std of the features over the train split (all sequences if no train split has any).
  motion::FeatureStats train, all_rows;
  for (const auto& [key, st] : feature_stats_) {
    const auto slash = key.find('/');
    all_rows.merge(st);
    if (split[key.substr(0, slash)][key.substr(slash + 1)] == "train") train.merge(st);
  }
  const motion::FeatureStats& used = train.rows() > 0 ? train : all_rows;
  if (used.rows() > 0) {
    const auto m = used.mean(), sd = used.std_grouped();
    const std::vector<float> mf(m.begin(), m.end()), sf(sd.begin(), sd.end());
    write_npy_f32((fs::path(staging_) / "Mean.npy").string(), {mf.size()}, mf.data());
    write_npy_f32((fs::path(staging_) / "Std.npy").string(), {sf.size()}, sf.data());
    write_file_atomic((fs::path(staging_) / "mean_std.json").string(),
                      json{{"split", train.rows() > 0 ? "train" : "all"}, {"rows", used.rows()},
                           {"std", "population std per dimension, then averaged within each of the 7 slices (HumanML3D)"}}
                              .dump(1) + "\n");
  }

  replace_folder(staging_, out_);
  finished_ = true;
  if (print_) std::cout << table_ << std::flush;
  spdlog::info("dataset_writer: {} sequences written to {}", metas_.size(), out_);
}

}  // namespace pr
