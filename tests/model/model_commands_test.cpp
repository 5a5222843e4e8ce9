// `primereach train`, `generate` and `evaluate` end to end at the tiny size on a dataset curated
// from generated recordings: pretrain → fine-tune → resume → generate (with and without L_opt) →
// evaluate; and the errors bad input gets.
#include <filesystem>
#include <fstream>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "model/training.hpp"
#include "nodes/io/npy.hpp"
#include "util/scenario_util.hpp"
#include "util/test_util.hpp"

namespace pr {
namespace model_commands_test {  // named: a folder's tests are one unity build (tests/CMakeLists.txt)

namespace fs = std::filesystem;
using json = nlohmann::json;

// The evaluation tests' four generated recordings (the seeded split, by name, makes one of them test).
const std::string& dataset() {
  static const std::string dir = [] {
    const std::string d = test::temp_dir("model_cmds") + "/ds";
    std::string paths;
    for (int s = 1; s <= 4; ++s) paths += " " + test::scenario("eval_rec" + std::to_string(s), 120, 6, s);
    EXPECT_EQ(test::run_binary("curate --format adt" + paths + " --out " + d, d + ".log"), 0) << test::read_text(d + ".log");
    return d;
  }();
  return dir;
}

int test_sequences(const std::string& ds) {
  const json index = test::read_json(ds + "/index.json");
  int n = 0;
  for (const auto& s : index["sequences"]) n += s["split"] == "test" && s["n_frames"].get<int>() > 0;
  return n;
}

TEST(ModelCommands, PretrainFineTuneGenerateEvaluate) {
  const std::string& ds = dataset();
  const int n_test = test_sequences(ds);
  ASSERT_GT(n_test, 0);
  const std::string d = test::temp_dir("model_cmds_run");
  const std::string pre = d + "/pre.pt", ft = d + "/ft.pt";
  ASSERT_EQ(test::run_binary("train --size tiny --dataset " + ds + " --steps 6 --batch 4 --out " + pre + " --threads 1",
                             d + "/pre.log"),
            0)
      << test::read_text(d + "/pre.log");
  ASSERT_EQ(test::run_binary("train --init " + pre + " --dataset " + ds + " --condition object-location --steps 4 --batch 4 --out " +
                                 ft + " --threads 1",
                             d + "/ft.log"),
            0)
      << test::read_text(d + "/ft.log");
  EXPECT_TRUE(fs::exists(ft + ".loss.csv"));
  // Resuming to more steps continues from the checkpoint.
  ASSERT_EQ(test::run_binary("train --resume " + ft + " --steps 6 --out " + ft + " --threads 1", d + "/resume.log"), 0)
      << test::read_text(d + "/resume.log");
  {
    const model::TrainingState s = model::load_checkpoint(ft);
    EXPECT_EQ(s.step, 6);
    EXPECT_EQ(s.config.condition, model::Condition::object_location);
    EXPECT_EQ(s.info["stage"], "finetune");
    EXPECT_TRUE(s.info.contains("parent"));
    // The defaults when fine-tuning with a P&R condition (deviations, README).
    EXPECT_TRUE(s.config.time_to_arrival);
    EXPECT_EQ(s.info["normalisation"], "fine-tuning data");
  }
  const std::string plain = d + "/pred-plain", lopt = d + "/pred-lopt";
  ASSERT_EQ(test::run_binary("generate --checkpoint " + ft + " --dataset " + ds + " --out " + plain + " --steps 5 --seed 4 --threads 1",
                             d + "/gen.log"),
            0)
      << test::read_text(d + "/gen.log");
  ASSERT_EQ(test::run_binary("generate --checkpoint " + ft + " --dataset " + ds + " --out " + lopt +
                                 " --dno-iters 2 --dno-steps 2 --seed 4 --threads 1 --method lopt",
                             d + "/lopt.log"),
            0)
      << test::read_text(d + "/lopt.log");
  const json g = test::read_json(lopt + "/generation.json");
  EXPECT_EQ(g["seed"], 4);
  EXPECT_EQ(g["condition"], "object-location");
  EXPECT_EQ(g["dno"]["iterations"], 2);
  ASSERT_EQ(g["sequences"].size(), static_cast<std::size_t>(n_test));
  for (const auto& s : g["sequences"]) {
    const NpyArray a = read_npy(lopt + "/" + s["id"].get<std::string>() + ".npy");
    ASSERT_EQ(a.shape.size(), 3u);
    EXPECT_EQ(a.shape[0], s["frames"].get<std::size_t>());
    EXPECT_EQ(a.shape[1], 22u);
    EXPECT_EQ(s["dno_iterations"], 2);
  }
  // The same seed gives the same motion.
  const std::string again = d + "/pred-again";
  ASSERT_EQ(test::run_binary("generate --checkpoint " + ft + " --dataset " + ds + " --out " + again + " --steps 5 --seed 4 --threads 1",
                             d + "/again.log"),
            0);
  for (const auto& f : fs::directory_iterator(plain)) {
    if (f.path().extension() != ".npy") continue;
    EXPECT_EQ(read_npy(f.path().string()).data, read_npy((fs::path(again) / f.path().filename()).string()).data);
  }
  // A released model (EMA weights only, provenance added) generates the same motion, is smaller,
  // can be fine-tuned from, and refuses to be resumed.
  const std::string rel = d + "/released.pt";
  ASSERT_EQ(test::run_binary("release " + ft + " --out " + rel + " --note corpus_sha256=abc123", d + "/release.log"), 0)
      << test::read_text(d + "/release.log");
  EXPECT_LT(fs::file_size(rel), fs::file_size(ft) / 2);
  {
    const model::TrainingState r = model::load_checkpoint(rel);
    EXPECT_TRUE(r.ema_only);
    EXPECT_EQ(r.step, 6);
    EXPECT_EQ(r.info["release"]["corpus_sha256"], "abc123");
    EXPECT_EQ(r.info["stage"], "finetune");
    const json provenance = test::read_json(d + "/released.json");
    EXPECT_EQ(provenance["step"], 6);
    EXPECT_EQ(provenance["info"]["release"]["corpus_sha256"], "abc123");
    EXPECT_EQ(provenance["config"]["condition"], "object-location");
  }
  const std::string from_release = d + "/pred-release";
  ASSERT_EQ(test::run_binary("generate --checkpoint " + rel + " --dataset " + ds + " --out " + from_release +
                                 " --steps 5 --seed 4 --threads 1",
                             d + "/gen-release.log"),
            0)
      << test::read_text(d + "/gen-release.log");
  for (const auto& f : fs::directory_iterator(plain)) {
    if (f.path().extension() != ".npy") continue;
    EXPECT_EQ(read_npy(f.path().string()).data, read_npy((fs::path(from_release) / f.path().filename()).string()).data);
  }
  EXPECT_EQ(test::run_binary("train --resume " + rel + " --steps 8 --out " + d + "/no.pt --threads 1", d + "/no.log"), 65);
  EXPECT_TRUE(test::contains(test::read_text(d + "/no.log"), "released (EMA-only)")) << test::read_text(d + "/no.log");
  EXPECT_FALSE(fs::exists(d + "/no.pt"));
  ASSERT_EQ(test::run_binary("train --init " + rel + " --dataset " + ds + " --condition goal-pose --steps 2 --batch 4 --out " + d +
                                 "/ft2.pt --threads 1",
                             d + "/ft2.log"),
            0)
      << test::read_text(d + "/ft2.log");
  EXPECT_EQ(test::run_binary("release " + d + "/missing.pt --out " + d + "/r2.pt", d + "/r2.log"), 65);
  EXPECT_TRUE(test::contains(test::read_text(d + "/r2.log"), "missing.pt")) << test::read_text(d + "/r2.log");
  // evaluate reads the predictions: every test sequence evaluated, none skipped.
  ASSERT_EQ(test::run_binary("evaluate --strict --dataset " + ds + " --pred " + plain + " --method plain --condition object-location --pred " +
                                 lopt + " --method lopt --condition object-location --out " + d + "/eval",
                             d + "/eval.log"),
            0)
      << test::read_text(d + "/eval.log");
  const json m = test::read_json(d + "/eval/metrics.json");
  int rows = 0;
  for (const auto& r : m["per_sequence"]) rows += r["method"] == "lopt";
  EXPECT_EQ(rows, n_test);
}

// `primereach run` hands a graph with a generator node to primereach-model: the curation graph
// with generator and metrics nodes gives the motion `generate` makes from the curated dataset,
// and the method's rows.
TEST(ModelCommands, GeneratorNodeInACurationGraph) {
  const std::string d = test::temp_dir("model_cmds_graph");
  const std::string ckpt = d + "/ft.pt";
  ASSERT_EQ(test::run_binary("train --size tiny --dataset " + dataset() + " --condition object-location --steps 2 --batch 2 --out " +
                                 ckpt + " --threads 1",
                             d + "/train.log"),
            0)
      << test::read_text(d + "/train.log");
  std::string paths;
  for (int s = 1; s <= 4; ++s) paths += " " + test::scenario("eval_rec" + std::to_string(s), 120, 6, s);
  ASSERT_EQ(test::run_binary("curate --format adt" + paths + " --out " + d + "/ds --print-graph", d + "/line.txt"), 0);
  std::string line = test::read_text(d + "/line.txt");
  line = line.substr(line.find("adt_reader"));
  line = line.substr(0, line.find('\n'));
  const auto cut = line.find(" ! dataset_writer");
  ASSERT_NE(cut, std::string::npos) << line;
  line = line.substr(0, cut) + " ! generator checkpoint=" + ckpt + " split=test sampler=ddim steps=4 batch=4 threads=1 out=" + d +
         "/pred ! metrics out=" + d + "/eval print=false" + line.substr(cut);
  ASSERT_EQ(test::run_binary("run \"" + line + "\"", d + "/run.log"), 0) << test::read_text(d + "/run.log");

  const int n_test = test_sequences(d + "/ds");
  ASSERT_GT(n_test, 0);
  const json m = test::read_json(d + "/eval/metrics.json");
  int rows = 0;
  for (const auto& r : m["per_sequence"]) rows += r["method"] == "P&R w/o L_opt";
  EXPECT_EQ(rows, n_test);
  // The generate command on the dataset the same graph wrote.
  ASSERT_EQ(test::run_binary("generate --checkpoint " + ckpt + " --dataset " + d + "/ds --out " + d +
                                 "/cmd --sampler ddim --steps 4 --batch 4 --threads 1",
                             d + "/gen.log"),
            0)
      << test::read_text(d + "/gen.log");
  int compared = 0;
  for (const auto& f : fs::directory_iterator(d + "/cmd")) {
    if (f.path().extension() != ".npy") continue;
    const NpyArray a = read_npy(f.path().string()), b = read_npy(d + "/pred/" + f.path().filename().string());
    ASSERT_EQ(a.shape, b.shape);
    double worst = 0;
    for (std::size_t i = 0; i < a.data.size(); ++i) worst = std::max(worst, std::abs(a.data[i] - b.data[i]));
    EXPECT_LT(worst, 1e-3) << f.path();
    ++compared;
  }
  EXPECT_EQ(compared, n_test);
  // `primereach nodes` lists the generator too.
  ASSERT_EQ(test::run_binary("nodes", d + "/nodes.txt"), 0);
  EXPECT_TRUE(test::contains(test::read_text(d + "/nodes.txt"), "generator (node)"));
}

TEST(ModelCommands, BadInputGetsClearErrors) {
  const std::string d = test::temp_dir("model_cmds_bad");
  test::write_text(d + "/bad.pt", "not a checkpoint");
  EXPECT_EQ(test::run_binary("generate --checkpoint " + d + "/bad.pt --dataset " + dataset() + " --out " + d + "/p", d + "/1.log"), 65);
  EXPECT_TRUE(test::contains(test::read_text(d + "/1.log"), "bad.pt"));
  EXPECT_FALSE(fs::exists(d + "/p"));
  EXPECT_EQ(test::run_binary("train --dataset " + d + "/nothing --out " + d + "/x.pt", d + "/2.log"), 65);
  EXPECT_TRUE(test::contains(test::read_text(d + "/2.log"), "nothing"));
  EXPECT_EQ(test::run_binary("train --dataset " + dataset() + " --size huge --out " + d + "/x.pt", d + "/3.log"), 64);
  EXPECT_FALSE(fs::exists(d + "/x.pt"));
  EXPECT_EQ(test::run_binary("train --dataset " + dataset() + " --device tpu --out " + d + "/x.pt", d + "/4.log"), 64);
  // A loss weight below zero is refused by name before anything is trained.
  EXPECT_EQ(test::run_binary("train --dataset " + dataset() + " --velocity-loss -1 --out " + d + "/x.pt", d + "/4v.log"), 64);
  EXPECT_TRUE(test::contains(test::read_text(d + "/4v.log"), "--velocity-loss")) << test::read_text(d + "/4v.log");
  EXPECT_FALSE(fs::exists(d + "/x.pt"));
  // A text-only model cannot optimise towards a goal it is not told.
  const std::string pre = d + "/pre.pt";
  ASSERT_EQ(test::run_binary("train --size tiny --dataset " + dataset() + " --steps 1 --batch 2 --out " + pre, d + "/5.log"), 0);
  EXPECT_EQ(test::run_binary("generate --checkpoint " + pre + " --dataset " + dataset() + " --dno-iters 2 --out " + d + "/q", d + "/6.log"), 64);
  EXPECT_TRUE(test::contains(test::read_text(d + "/6.log"), "goal"));
}

// `bench model --only`: the parts asked for and no others; `gemm` times oneDNN's and the BLAS's
// sgemm on each of the size's 16 shapes (the BLAS is in the process: libtorch links it).
TEST(ModelCommands, BenchModelRunsOnlyThePartsAskedFor) {
  const std::string d = test::temp_dir("bench_model_only");
  ASSERT_EQ(test::run_binary("bench model --sizes tiny --quick --frames 20 --train-batch 2 --train-frames 20 --only gemm "
                             "--only forward --json " + d + "/b.json",
                             d + "/b.log"),
            0)
      << test::read_text(d + "/b.log");
  const json r = test::read_json(d + "/b.json")["tiny"];
  EXPECT_TRUE(r.contains("forward_b1_ms"));
  EXPECT_TRUE(r.contains("forward_b32_ms"));
  EXPECT_FALSE(r.contains("sample_s"));
  EXPECT_FALSE(r.contains("dno_iter_s"));
  EXPECT_FALSE(r.contains("train_step_s"));
  ASSERT_EQ(r["gemm"].size(), 16u);
  for (const auto& g : r["gemm"]) {
    EXPECT_GT(g["onednn_gflops"].get<double>(), 0) << g.dump();
    EXPECT_GT(g["blas_gflops"].get<double>(), 0) << g.dump();
  }
  EXPECT_EQ(r["gemm"][3]["M"], 20);   // one motion's frames, the second feed-forward layer:
  EXPECT_EQ(r["gemm"][3]["N"], 32);   // [20 × 64] · [32 × 64]ᵀ at the tiny size
  EXPECT_EQ(r["gemm"][3]["K"], 64);
  EXPECT_EQ(r["gemm"][15]["M"], 40);  // the training batch, 2 × 20 frames
  EXPECT_NE(test::run_binary("bench model --sizes tiny --only everything", d + "/c.log"), 0);
  // A PRIMEREACH_GEMM it does not know is a usage error naming the value, before any work.
  ::setenv("PRIMEREACH_GEMM", "bogus", 1);
  const int rc = test::run_binary("bench model --sizes tiny --quick --only forward", d + "/d.log");
  ::unsetenv("PRIMEREACH_GEMM");
  EXPECT_EQ(rc, 64);
  EXPECT_TRUE(test::contains(test::read_text(d + "/d.log"), "PRIMEREACH_GEMM must be onednn, blas or torch, not 'bogus'"));
}

}  // namespace model_commands_test
}  // namespace pr
