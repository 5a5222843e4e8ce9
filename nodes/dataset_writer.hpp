#pragma once
// dataset_writer — writes the curated dataset folder (shared by all streams of a graph).
//
// Input:  StreamInfo, Sequence, Discard, ErrorReport, EndOfStream; other messages are ignored.
// Output: nothing downstream; the folder `out`:
//   index.json         {"sequences": [...], "discarded": {reason: count}, "recordings": [...], ...}
//   joints/<id>.npy    (N,22,3) float32, frames s..e, Y-up metres (numpy-loadable)
//   context/<id>.npy   (2,22,3) float32, frames s−1 and e+1 (initial velocity, features)
//   features/<id>.npy  (N,263) float32 HumanML3D features, conditions/<id>.npy (201,) float32
//                      [x¹, x¹ − x⁰, x^N, o] — when a feature_encoder ran (joints and target are
//                      then in each sequence's canonical frame, index.json says which)
//   gaze/<id>.npy      (N,3) float32 unit gaze direction per frame (NaN where none), same frame as
//                      the joints — only for recordings with gaze
//   Mean.npy, Std.npy  (263,) float32 over the train split's features (Std group-averaged), and
//                      mean_std.json (which split, how many rows)
//   discarded.csv      one row per dropped event: dataset,recording,key,action,t_event_s,stage,reason,
//                      window_start_s (the prime window's start, empty before the prime detector);
//                      rows sorted as text
//   stats.json         the paper's Table 1 per dataset (mean ± std, summed in sequence-id order),
//                      also printed
// Nothing depends on the order in which streams arrive: sequences and their statistics go by id,
// "recordings" by (dataset, recording), discarded.csv rows as sorted text, Mean/Std by recording.
// Splits: per dataset, recordings sorted by id, shuffled with split_seed, the first
// round(train_fraction·n) are train; every sequence takes its recording's side.
//
// Offline (live = false, the default): everything is written into `out`.partial-<pid> and renamed
// into place at finish, so `out` is never half-written; an earlier `out` is replaced only when the
// new one is complete. A fatal ErrorReport reaching the writer means the run failed (the run then
// exits 70; e.g. a zmq sender died mid-stream): finish() publishes nothing — the staging folder is
// removed, `out` is not created, an earlier `out` is left untouched — and logs the first fatal error.
//
// Live (live = true, for graphs that run until SIGINT and may be SIGKILLed): files go straight
// into `out` (created if missing). Per Sequence, its .npy files are each written atomically (temp +
// rename) and fsync'd with their folders, THEN one line is appended to out/journal.jsonl and
// fsync'd; a sequence is complete once its line, '\n' included, is on disk. index.json, stats.json,
// Mean.npy, Std.npy, mean_std.json and discarded.csv are rewritten atomically (temp + rename) from
// the journal after every index_every new sequences, or — checked when a message arrives — once
// index_interval_s have passed since the last rewrite and something changed, on (re)opening a
// non-empty journal, and at finish. journal.jsonl is append-only; one JSON object per line, the
// first key "type":
//   {"type":"recording","session":S,"stream":N,"dataset":..,"recording":..,"source":..}
//       a recording's first appearance, or a stream renaming itself (N: the stream id; S: the
//       session, 1 + the largest S journaled when it opened)
//   {"type":"sequence", <the sequence's index.json object without "split">}
//   {"type":"discard","dataset":..,"recording":..,"key":..,"action":..,"t_event_ns":int,
//    "window_start_ns":int|null,"stage":..,"reason":..}
//   {"type":"error","node":..,"where":..,"message":..}
//   {"type":"end","session":S,"stream":N,"dataset":..,"recording":..,"counters":{name:int}}
//       an EndOfStream of the recording first journaled as (S, N)
// Restart on the same `out`: the journal is read back (a last line without '\n' — a write cut by a
// kill — is truncated away with a warning; any other unreadable line is an error naming
// journal.jsonl:LINE, skipped), stale temp files are removed, and, when every line was readable,
// .npy files of sequences that never reached the journal too. What an earlier session journaled is
// then skipped when it comes again, counted as a duplicate: a Sequence with the same id, a Discard
// with the same (dataset, recording, key, action, t_event), an ErrorReport with the same (node,
// where, message), an EndOfStream of a recording that already ended. Within one session live mode
// does what offline mode does (a second Sequence with an id is an error and skipped). A second
// live writer on an `out` in use fails (journal.jsonl is flock'ed); an `out` holding an offline
// dataset (index.json without journal.jsonl) is a configuration error.
// For the same input of one stream in one uninterrupted session, every file equals the offline
// one, index.json included; after a restart that replays the input, too, but for Mean/Std. What
// legitimately differs: (1) live keeps one "recordings" entry per (dataset, recording): a recording on two
// streams of one session is one entry whose counters add up (offline: one entry per stream), and a
// recording that comes again after a restart maps onto its earlier entry; (2) after a restart,
// Mean/Std of the earlier sessions' sequences come from their float32 features/*.npy, so they can
// differ from offline in the last float32 bit.
// Between rewrites, index.json lags the journal; splits may change while recordings are added.
// Memory holds metadata only (ids, journal offsets, per-recording feature sums), never features.
// finish() logs this session's sequences written, duplicates skipped and index rewrites.
//
// Parameters: out (required), split_seed = 0, train_fraction = 0.7, print = true,
//             live = false, index_every = 20 (sequences; 0: off), index_interval_s = 5 (0: off);
//             index_every and index_interval_s matter only when live; feature_stats = false (also
//             write feature_stats.json: each recording's exact feature accumulators, which a merge
//             of shards needs for Mean/Std with the same bits).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <map>
#include <set>
#include <string>
#include <vector>

#include "nodes/motion/motion.hpp"
#include "nodes/node.hpp"

namespace pr {

struct SequenceStats {
  double duration_s = 0, prime_gap_s = 0, body_movement_m = 0, hand_movement_m = 0;
};

/// Table-1 quantities of one sequence (curation.md §9); joints are frames s−1..e+1.
SequenceStats sequence_stats(const Sequence& s);

/// Seeded 70/30 assignment of sorted recording ids: returns id → "train"/"test".
std::map<std::string, std::string> split_recordings(std::vector<std::string> ids, std::uint64_t seed,
                                                    double train_fraction);

class DatasetWriter : public Node {
 public:
  explicit DatasetWriter(const Params& p);
  ~DatasetWriter() override;
  std::string type() const override { return "dataset_writer"; }
  Placement placement() const override { return Placement::kShared; }
  void process(const Envelope& in, Emitter& out) override;
  void finish(Emitter& out) override;

  /// Adds a finished dataset folder of its own (one shard's unit: one recording's curate, written
  /// with feature_stats=true) as if its streams had run here: entries, files (copied), recordings,
  /// discards, errors and the exact feature statistics. finish() then writes the merged dataset,
  /// byte-identical to one run over all the units' recordings, reading the units' entries and
  /// discard rows back in order (memory per recording, not per sequence). Offline mode only.
  /// finish() throws on a sequence id that two units hold.
  void merge_unit(const std::string& unit_dir);

  /// The statistics table printed at the end (Markdown).
  const std::string& table() const { return table_; }
  const std::string& out_dir() const { return out_; }

  /// Live mode, this session: sequences written, Sequences skipped as already journaled, other
  /// messages skipped as already journaled (discards, errors, ends), index rewrites.
  struct LiveCounters {
    std::int64_t written = 0, duplicates = 0, other_duplicates = 0, rewrites = 0;
  };
  LiveCounters live_counters() const { return {written_, duplicates_, other_duplicates_, rewrites_}; }

 private:
  void process_message(const Envelope& in, Emitter& out);  // process(), which fails the dataset on an OutputError
  // Per-sequence metadata stays on disk (offline: a spill file in the staging folder; live: the
  // journal) so that memory does not grow with the recording; only what sorting and the split need
  // is kept.
  struct Meta {
    std::string id, dataset, recording;
    std::uint64_t offset = 0, length = 0;
  };
  struct Running {  // Welford mean / population std, in O(1) memory
    std::size_t n = 0;
    double mean = 0, m2 = 0;
    void add(double x) {
      ++n;
      const double d = x - mean;
      mean += d / static_cast<double>(n);
      m2 += d * (x - mean);
    }
    double std() const { return n ? std::sqrt(m2 / static_cast<double>(n)) : 0.0; }
  };
  struct DatasetStats {
    std::size_t sequences = 0, no_motion = 0;
    std::map<std::string, std::size_t> per_recording;
    Running duration, gap, body, hand;
  };
  struct RecordingInfo {
    std::string dataset, recording, source;
    std::map<std::string, std::int64_t> counters;
    bool ended = false;
    bool ended_earlier = false;  // live: an earlier session journaled its end
    bool journaled = false;      // live: its "recording" line is in the journal
  };
  // (session, stream): index.json lists recordings in this order (offline: session 0).
  using RecKey = std::pair<std::uint64_t, std::uint64_t>;
  std::map<std::string, motion::FeatureStats> feature_stats_;  // by "dataset/recording"

  void ensure_staging();
  void write_sequence(const Sequence& s);
  std::vector<std::string> write_sequence_files(const Sequence& s);
  void add_stats(const std::string& dataset, const std::string& recording, const SequenceStats& st, bool has_motion);
  RecordingInfo& recording_for(StreamId stream);
  void count_discard(const std::string& dataset, const std::string& reason);
  // index.json, stats.json, Mean/Std (and, live, discarded.csv) into dir_, from the metadata.
  void write_outputs();
  void write_index(const std::map<std::string, std::map<std::string, std::string>>& split);

  // Live mode.
  void open_live();
  void replay_journal();
  void replay_line(const std::string& line, std::uint64_t offset);
  void remove_leftovers(bool orphans);
  std::uint64_t append_journal(const std::string& line);
  void live_stream_info(StreamId stream, const StreamInfo& s);
  void maybe_rewrite();
  void rewrite();
  std::string read_line_at(std::uint64_t offset, std::uint64_t length) const;

  std::string out_, staging_;
  std::string dir_;  // where files go: staging_ (offline) or out_ (live)
  std::uint64_t seed_;
  double train_fraction_;
  bool print_;
  bool live_;
  bool save_feature_stats_;             // feature_stats.json: the exact per-recording accumulators
  std::uint64_t next_merged_stream_ = 1;  // merge_unit: stream numbers for the units' recordings
  long long index_every_;
  double index_interval_s_;
  bool staged_ = false, finished_ = false;
  std::FILE* spill_ = nullptr;
  std::uint64_t spill_size_ = 0;
  std::vector<Meta> metas_;
  std::map<std::string, bool> ids_;  // id → journaled by an earlier session (live)
  std::map<std::string, DatasetStats> stats_;  // by dataset
  std::map<std::string, std::int64_t> discarded_;
  std::map<std::string, std::map<std::string, std::int64_t>> discarded_by_dataset_;
  std::FILE* discarded_csv_ = nullptr;
  std::vector<std::string> discard_rows_;  // offline: sorted and written at finish
  std::map<RecKey, RecordingInfo> recordings_;
  std::vector<ErrorReport> errors_;
  std::int64_t error_count_ = 0;
  std::string failure_;  // the first fatal ErrorReport (offline: then nothing is published)
  std::size_t index_entries_ = 0;  // sequences in the last index.json written
  // merge_unit: the units' sorted index entries and discard rows, read back at finish by a k-way
  // merge (io/sorted_merge.hpp), so a merge's memory does not grow with the number of sequences.
  struct MergedUnit {
    std::string index_path, csv_path, first_id, first_row;
  };
  std::vector<MergedUnit> merged_units_;
  std::string table_;

  // Live state: the journal, what earlier sessions wrote (to skip it again), the rewrite triggers.
  int journal_fd_ = -1;
  std::uint64_t journal_size_ = 0;
  std::uint64_t session_ = 0;
  std::map<StreamId, RecKey> stream_key_;                         // this session's streams
  std::map<std::pair<std::string, std::string>, RecKey> by_name_;  // (dataset, recording) → entry
  std::vector<std::pair<std::uint64_t, std::uint64_t>> discard_lines_;  // journal offset, length
  std::set<std::string> earlier_discards_, earlier_errors_;
  bool dirty_ = false;
  long long new_sequences_ = 0;  // since the last rewrite
  std::chrono::steady_clock::time_point last_rewrite_;
  std::int64_t written_ = 0, duplicates_ = 0, other_duplicates_ = 0, rewrites_ = 0;
};

}  // namespace pr
