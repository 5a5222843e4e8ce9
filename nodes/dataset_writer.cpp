#include "nodes/dataset_writer.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fmt/format.h>
#include <iostream>
#include <nlohmann/json.hpp>
#include <random>
#include <spdlog/spdlog.h>
#include <unistd.h>

#include "nodes/io/atomic_file.hpp"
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

struct MeanStd {
  double mean = 0, std = 0;
  std::size_t n = 0;
};
MeanStd mean_std(const std::vector<double>& v) {
  MeanStd m;
  m.n = v.size();
  if (v.empty()) return m;
  for (double x : v) m.mean += x;
  m.mean /= static_cast<double>(v.size());
  for (double x : v) m.std += (x - m.mean) * (x - m.mean);
  m.std = std::sqrt(m.std / static_cast<double>(v.size()));  // population std (numpy default)
  return m;
}

std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) { if (c == '"') q += '"'; q += c; }
  return q + "\"";
}

}  // namespace

DatasetWriter::DatasetWriter(const Params& p)
    : out_(p.required("out")),
      seed_(static_cast<std::uint64_t>(p.integer("split_seed", 0))),
      train_fraction_(p.real("train_fraction", 0.7)),
      print_(p.flag("print", true)) {
  if (train_fraction_ < 0 || train_fraction_ > 1) throw ConfigError("dataset_writer: train_fraction must be in [0, 1]");
  while (out_.size() > 1 && out_.back() == '/') out_.pop_back();
  staging_ = fmt::format("{}.partial-{}", out_, ::getpid());
  discarded_csv_ = "dataset,recording,key,action,t_event_s,stage,reason\n";
  p.check_all_used(type());
}

DatasetWriter::~DatasetWriter() {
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
  staged_ = true;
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
    case MsgType::kSequence: {
      ensure_staging();
      Sequence s = *in.get<Sequence>();
      if (entries_.count(s.id)) {
        ++error_count_;
        errors_.push_back({type(), s.id, "duplicate sequence id; second one skipped", false});
        spdlog::error("dataset_writer: duplicate sequence id {}", s.id);
        return;
      }
      SequenceStats st = sequence_stats(s);
      if (s.n_frames > 0) {
        const std::size_t n = static_cast<std::size_t>(s.n_frames);
        auto main = frames_f32(s.joints, 1, n + 1);
        write_npy_f32((fs::path(staging_) / "joints" / (s.id + ".npy")).string(), {n, kBodyJoints, 3}, main.data());
        std::vector<BodyPose> ctx = {s.joints.front(), s.joints.back()};
        auto c = frames_f32(ctx, 0, 2);
        write_npy_f32((fs::path(staging_) / "context" / (s.id + ".npy")).string(), {2, kBodyJoints, 3}, c.data());
      }
      s.joints.clear();
      s.joints.shrink_to_fit();
      std::string id = s.id;
      entries_.emplace(std::move(id), Entry{std::move(s), st});
      return;
    }
    case MsgType::kDiscard: {
      const auto* d = in.get<Discard>();
      const auto& r = recordings_[in.header.stream];
      ++discarded_[d->reason];
      ++discarded_by_dataset_[r.dataset][d->reason];
      discarded_csv_ += fmt::format("{},{},{},{},{:.6f},{},{}\n", csv_field(r.dataset), csv_field(r.recording),
                                    csv_field(d->event.key), to_string(d->event.action), ns_to_s(d->event.t_event),
                                    csv_field(d->stage), csv_field(d->reason));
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

  json seqs = json::array();
  struct Acc { std::vector<double> dur, gap, body, hand; std::size_t n = 0, train = 0, test = 0, no_motion = 0; };
  std::map<std::string, Acc> acc;
  for (auto& [id, e] : entries_) {
    const Sequence& s = e.seq;
    const std::string side = split[s.dataset][s.recording];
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
              {"prime_kind", s.prime_kind},
              {"prime_frame", s.prime_frame},
              {"first_frame", s.first_frame},
              {"n_frames", s.n_frames},
              {"has_motion", s.n_frames > 0},
              {"target", t},
              {"split", side},
              {"text", s.text},
              {"prime_gap_s", e.stats.prime_gap_s}};
    if (s.n_frames > 0) {
      j["joints"] = "joints/" + s.id + ".npy";
      j["context"] = "context/" + s.id + ".npy";
      j["duration_s"] = e.stats.duration_s;
      j["body_movement_m"] = e.stats.body_movement_m;
      j["hand_movement_m"] = e.stats.hand_movement_m;
    }
    seqs.push_back(std::move(j));
    for (const std::string& key : {s.dataset, std::string("all")}) {
      Acc& a = acc[key];
      ++a.n;
      (side == "train" ? a.train : a.test)++;
      a.gap.push_back(e.stats.prime_gap_s);
      if (s.n_frames > 0) {
        a.dur.push_back(e.stats.duration_s);
        a.body.push_back(e.stats.body_movement_m);
        a.hand.push_back(e.stats.hand_movement_m);
      } else {
        ++a.no_motion;
      }
    }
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

  json index = {{"format", "primereach-dataset"},
                {"version", 1},
                {"fps", 20},
                {"frame", "Y-up world metres; joints/<id>.npy are frames s..e, context/<id>.npy frames s-1 and e+1"},
                {"split_seed", seed_},
                {"train_fraction", train_fraction_},
                {"sequences", seqs},
                {"discarded", disc},
                {"discarded_by_dataset", disc_ds},
                {"recordings", recs},
                {"error_count", error_count_},
                {"errors", errs}};
  write_file_atomic((fs::path(staging_) / "index.json").string(), index.dump(1) + "\n");
  write_file_atomic((fs::path(staging_) / "discarded.csv").string(), discarded_csv_);

  // Table 1: mean ± std per dataset.
  json stats = json::object();
  table_ = "| Dataset | #P&R seq. | train/test | Sequence duration (s) | Prime gap (s) | Body movement (m) | Hand movement (m) | no motion | discarded |\n"
           "|---|---|---|---|---|---|---|---|---|\n";
  auto cell = [](const MeanStd& m) { return m.n ? fmt::format("{:.2f} ± {:.2f}", m.mean, m.std) : std::string("--"); };
  auto js = [](const MeanStd& m) { return json{{"mean", m.mean}, {"std", m.std}, {"n", m.n}}; };
  std::vector<std::string> names;
  for (const auto& [ds, a] : acc) if (ds != "all") names.push_back(ds);
  for (const auto& [ds, m] : discarded_by_dataset_) if (!acc.count(ds)) names.push_back(ds);
  std::sort(names.begin(), names.end());
  names.push_back("all");
  for (const auto& ds : names) {
    Acc a = acc.count(ds) ? acc[ds] : Acc{};
    std::int64_t nd = 0;
    if (ds == "all") for (const auto& [k, v] : discarded_) nd += v;
    else if (discarded_by_dataset_.count(ds)) for (const auto& [k, v] : discarded_by_dataset_[ds]) nd += v;
    MeanStd dur = mean_std(a.dur), gap = mean_std(a.gap), body = mean_std(a.body), hand = mean_std(a.hand);
    stats[ds] = {{"sequences", a.n}, {"train", a.train}, {"test", a.test}, {"no_motion", a.no_motion},
                 {"discarded", nd}, {"duration_s", js(dur)}, {"prime_gap_s", js(gap)},
                 {"body_movement_m", js(body)}, {"hand_movement_m", js(hand)}};
    table_ += fmt::format("| {} | {} | {}/{} | {} | {} | {} | {} | {} | {} |\n", ds, a.n, a.train, a.test, cell(dur),
                          cell(gap), cell(body), cell(hand), a.no_motion, nd);
  }
  json stats_doc = {{"definition", "mean ± population std over sequences (curation.md §9); duration = (e − s)/20 s, "
                                   "prime gap = t_e − t_p, movements = max displacement from the first frame"},
                    {"datasets", stats}};
  write_file_atomic((fs::path(staging_) / "stats.json").string(), stats_doc.dump(1) + "\n");

  // Swap the finished folder into place.
  std::error_code ec;
  std::string old;
  if (fs::exists(out_)) {
    old = fmt::format("{}.old-{}", out_, ::getpid());
    fs::remove_all(old, ec);
    fs::rename(out_, old);
  }
  fs::rename(staging_, out_);
  if (!old.empty()) fs::remove_all(old, ec);
  finished_ = true;
  if (print_) std::cout << table_ << std::flush;
  spdlog::info("dataset_writer: {} sequences written to {}", entries_.size(), out_);
}

}  // namespace pr
