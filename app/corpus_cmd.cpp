// primereach corpus — a training corpus in one command: generated recordings (ADT layout, known
// ground truth), as many as it takes to reach --sequences curated sequences with motion, plus the
// bundled mocap when the data path has it, curated into one dataset with the usual seeded split by
// recording (the held-back test split), and corpus.json recording how it was made and its checksum.
//
//   OUT/recordings/scene-S-K   the generated recordings (seed S of the corpus, recording K)
//   OUT/dataset/               the curated dataset (primereach curate's layout)
//   OUT/corpus.json            options, recordings and their seeds, sequences per split,
//                              dataset_sha256 (eval::dataset_checksum), binary_sha256, seconds
//
// Recordings are generated in rounds, on all cores: the first round measures how many sequences a
// recording gives, the next ones make up what is missing. Another --seed gives recordings that
// share nothing with this corpus (a second, unseen corpus for evaluation).
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fmt/format.h>
#include <fstream>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>
#include <thread>

#include "app/cli.hpp"
#include "app/curation_graph.hpp"
#include "graphs/runner.hpp"
#include "graphs/shards.hpp"
#include "nodes/eval/evaluation.hpp"
#include "nodes/io/atomic_file.hpp"
#include "nodes/sim/scenario.hpp"

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace pr::cli {
namespace {

struct CorpusOptions {
  std::string out, data = default_data_dir();
  int sequences = 3000, objects = 16, jobs = 0, threads = 0, max_recordings = 2000;
  double minutes = 10;
  std::uint64_t seed = 1;
  bool mocap = true;
  // Every recording's situations (add_recording_situations); seed, folder, length and objects are
  // set per recording.
  sim::ScenarioOptions recording;
};

// Recording K of corpus seed S: seeds far apart, so corpora of different seeds never share one.
std::uint64_t recording_seed(std::uint64_t corpus_seed, int k) {
  return corpus_seed * 1'000'003ULL + static_cast<std::uint64_t>(k) + 1;
}

struct Counts {
  int train = 0, test = 0;
  int total() const { return train + test; }
};

Counts count_sequences(const std::string& dataset) {
  std::ifstream in(dataset + "/index.json");
  const json index = json::parse(in);
  Counts c;
  for (const auto& s : index.at("sequences"))
    if (s.value("n_frames", 0) > 0) ++(s.value("split", "") == "test" ? c.test : c.train);
  return c;
}

int run_corpus(const CorpusOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  const int jobs = o.jobs > 0 ? o.jobs : std::max(1u, std::thread::hardware_concurrency());
  const std::string recordings = o.out + "/recordings", dataset = o.out + "/dataset";
  fs::create_directories(recordings);
  std::vector<std::string> mocap;
  if (o.mocap && fs::exists(o.data + "/mocap"))
    for (const char* m : {"/mocap/bandai/dataset-1/data", "/mocap/cmu"})
      if (fs::exists(o.data + m)) mocap.push_back("bvh:" + o.data + m);
  if (o.mocap && mocap.empty()) spdlog::warn("corpus: no mocap under {} — generated recordings only", o.data);

  std::vector<std::string> made;  // recording folders, in K order
  auto generate = [&](int count) {
    const int first = static_cast<int>(made.size());
    made.resize(first + count);
    tbb::task_arena arena(jobs);
    arena.execute([&] {
      tbb::parallel_for(0, count, [&](int i) {
        sim::ScenarioOptions s = o.recording;
        const int k = first + i;
        s.seed = recording_seed(o.seed, k);
        s.out_dir = fmt::format("{}/scene-{}-{}", recordings, o.seed, k);
        s.duration_s = o.minutes * 60;
        s.objects = o.objects;
        if (!fs::exists(s.out_dir + "/ground_truth.json")) sim::write_scenario(s);  // a rerun keeps what is there
        made[k] = s.out_dir;
      });
    });
  };
  auto curate = [&] {
    CurateOptions c;
    c.format = "adt";
    c.out = dataset;
    for (const auto& m : made) c.paths.push_back("adt:" + m);
    c.paths.insert(c.paths.end(), mocap.begin(), mocap.end());
    GraphSpec g = curation_graph(c);
    for (auto& n : g.nodes)
      if (n.type == "dataset_writer") n.params.set("print", "false");
    RunOptions r;
    r.threads = o.threads;
    r.progress_interval_s = 5;
    const RunStats s = run_graph(g, r);
    if (s.errors > 0) spdlog::warn("corpus: curation reported {} error(s); see {}/index.json", s.errors, dataset);
    return count_sequences(dataset);
  };

  // Round 1 measures the yield per recording; later rounds make up the rest (10 % to spare).
  generate(std::min(o.max_recordings, std::max(jobs, 4)));
  Counts have = curate();
  spdlog::info("corpus: {} recordings → {} sequences", made.size(), have.total());
  while (have.total() < o.sequences && static_cast<int>(made.size()) < o.max_recordings) {
    const double per = std::max(1.0, static_cast<double>(have.total()) / static_cast<double>(made.size()));
    int more = static_cast<int>(std::ceil(1.1 * (o.sequences - have.total()) / per));
    more = std::clamp(more, 1, o.max_recordings - static_cast<int>(made.size()));
    spdlog::info("corpus: {} more recordings ({:.1f} sequences each so far)", more, per);
    generate(more);
    have = curate();
    spdlog::info("corpus: {} recordings → {} sequences", made.size(), have.total());
  }
  const double seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  json recs = json::array();
  for (int k = 0; k < static_cast<int>(made.size()); ++k)
    recs.push_back({{"name", fs::path(made[k]).filename().string()}, {"seed", recording_seed(o.seed, k)}});
  const json doc = {{"seed", o.seed},
                    {"minutes", o.minutes},
                    {"objects", o.objects},
                    {"shelves", o.recording.shelves},
                    {"hover", o.recording.hover_fraction},
                    {"regrasp", o.recording.regrasp_fraction},
                    {"early_glance", o.recording.early_glance_fraction},
                    {"target_sequences", o.sequences},
                    {"recordings", recs},
                    {"mocap", mocap},
                    {"sequences", have.total()},
                    {"train", have.train},
                    {"test", have.test},
                    {"dataset", fs::absolute(dataset).string()},
                    {"dataset_sha256", eval::dataset_checksum(dataset)},
                    {"binary_sha256", binary_sha256()},
                    {"seconds", seconds}};
  write_file_atomic(o.out + "/corpus.json", doc.dump(2) + "\n");
  std::cout << fmt::format("corpus: {} sequences with motion ({} train, {} test) from {} generated recordings{} in {:.0f} s → {}\n",
                           have.total(), have.train, have.test, made.size(), mocap.empty() ? "" : " and the bundled mocap",
                           seconds, dataset);
  if (have.total() < o.sequences) {
    spdlog::error("corpus: {} sequences, short of --sequences {} after --max-recordings {}", have.total(), o.sequences,
                  o.max_recordings);
    return kDataErr;
  }
  return kOk;
}

}  // namespace

void add_corpus(CLI::App& app, int& rc) {
  auto o = std::make_shared<CorpusOptions>();
  auto* c = app.add_subcommand("corpus", "a training corpus: generated recordings (+ the bundled mocap) curated into "
                                         "one dataset of at least --sequences sequences, with its test split");
  c->add_option("--out", o->out,
                "folder: recordings/, dataset/, corpus.json (a rerun keeps the recordings it finds there: give "
                "another folder for other recording options)")
      ->required();
  c->add_option("--sequences", o->sequences, "curated sequences with motion to reach")->capture_default_str()->check(CLI::Range(1, 10'000'000));
  c->add_option("--seed", o->seed, "corpus seed (another seed: recordings that share nothing)")->capture_default_str();
  c->add_option("--minutes", o->minutes, "length of each generated recording")->capture_default_str()->check(CLI::Range(0.5, 600.0));
  c->add_option("--objects", o->objects, "objects per recording")->capture_default_str()->check(CLI::Range(1, 1000));
  c->add_option("--data", o->data, "data path whose mocap/ is added (when present)")->capture_default_str();
  c->add_flag("!--no-mocap", o->mocap, "generated recordings only");
  add_recording_situations(c, o->recording);
  c->add_option("--jobs", o->jobs, "recordings generated at once (0 = all cores)");
  c->add_option("--threads", o->threads, "curation worker threads (0 = all cores)");
  c->add_option("--max-recordings", o->max_recordings, "stop generating after this many")->capture_default_str();
  c->callback([o, &rc] {
    rc = report_errors("corpus", [&] { return run_corpus(*o); });
  });
}

}  // namespace pr::cli
