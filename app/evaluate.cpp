// primereach evaluate — the paper's six metrics on a curated dataset's test split, for the
// ground truth itself, the Static baseline and any predictions, written as paper-ready tables.
#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <set>

#include <fmt/format.h>
#include <nlohmann/json.hpp>
#include <spdlog/spdlog.h>

#include "app/cli.hpp"
#include "nodes/eval/dataset_io.hpp"
#include "nodes/eval/evaluation.hpp"
#include "nodes/io/csv.hpp"
#include "nodes/readers/paths.hpp"

namespace fs = std::filesystem;
using json = nlohmann::json;

namespace pr::cli {
namespace {

struct EvaluateOptions {
  std::string dataset, out, split = "test", plot;
  std::vector<std::string> preds, methods, conditions;
  std::vector<long long> seeds;
  std::optional<double> theta0_deg;
  eval::MetricParams params;
  bool strict = false;
};

struct PredMethod {
  std::string dir, method, condition;
  json seed;  // null when unknown
  std::size_t evaluated = 0, skipped = 0;
  std::vector<std::string> extra;
};

std::vector<PredMethod> pred_methods(const EvaluateOptions& o) {
  const std::size_t n = o.preds.size();
  if (!o.methods.empty() && o.methods.size() != n) throw CLI::ValidationError("give one --method per --pred");
  if (o.conditions.size() > 1 && o.conditions.size() != n)
    throw CLI::ValidationError("give one --condition for all, or one per --pred");
  if (o.seeds.size() > 1 && o.seeds.size() != n) throw CLI::ValidationError("give one --seed for all, or one per --pred");
  std::vector<PredMethod> out;
  for (std::size_t i = 0; i < n; ++i) {
    PredMethod m;
    m.dir = o.preds[i];
    if (!fs::is_directory(m.dir)) throw CLI::ValidationError("--pred " + m.dir + ": not a folder");
    m.method = o.methods.empty() ? recording_name(fs::absolute(m.dir)) : o.methods[i];
    m.condition = o.conditions.empty() ? "unspecified" : o.conditions[o.conditions.size() == 1 ? 0 : i];
    // The generator records its seed beside its predictions; --seed overrides.
    if (!o.seeds.empty()) {
      m.seed = o.seeds[o.seeds.size() == 1 ? 0 : i];
    } else if (std::ifstream g(fs::path(m.dir) / "generation.json"); g) {
      try {
        const json j = json::parse(g);
        if (j.contains("seed")) m.seed = j["seed"];
      } catch (const json::exception& e) {
        spdlog::warn("evaluate: {}/generation.json: {}", m.dir, e.what());
      }
    }
    for (const PredMethod& other : out)
      if (other.method == m.method && other.condition == m.condition)
        throw CLI::ValidationError("two --pred folders named " + m.method + " under one condition; use --method");
    out.push_back(std::move(m));
  }
  return out;
}

int evaluate(const EvaluateOptions& o) {
  const auto started = std::chrono::steady_clock::now();
  std::vector<PredMethod> preds = pred_methods(o);
  const eval::DatasetIndex index = eval::read_index(o.dataset);

  std::vector<const eval::IndexEntry*> chosen;
  std::size_t no_motion = 0;
  for (const auto& e : index.sequences) {
    if (o.split != "all" && e.split != o.split) continue;
    if (e.n_frames == 0 || e.joints.empty()) {
      ++no_motion;  // primed events without a body (HD-EPIC): nothing to compare
      continue;
    }
    if (e.frame != "canonical")
      throw DataError(o.dataset + "/index.json",
                      e.id + ": joints are in the world frame; curate with the feature encoder (primereach curate does)");
    chosen.push_back(&e);
  }
  if (chosen.empty())
    throw DataError(o.dataset + "/index.json",
                    fmt::format("no sequence with motion in the '{}' split ({} sequences, {} without motion)", o.split,
                                index.sequences.size(), no_motion));

  eval::Evaluation ev(o.params);
  // θ₀: the option, or fitted on the training split's gaze.
  if (o.theta0_deg) {
    ev.set_theta0({}, eval::Theta0{*o.theta0_deg * M_PI / 180, "option", 0});
  } else {
    auto [per, fallback] = eval::fit_theta0(index, "train");
    for (const auto& [d, t] : per) spdlog::info("evaluate: θ₀ for {} = {:.2f}° (median over {} training gaze frames)", d, t.rad * 180 / M_PI, t.frames);
    if (fallback.source == "none")
      spdlog::warn("evaluate: no training sequence has gaze; θ₀ = 0 (uncalibrated head ray: it points low)");
    ev.set_theta0(std::move(per), fallback);
  }
  const auto static_pose = eval::mean_pose(index, "train");
  if (!static_pose) spdlog::warn("evaluate: no training sequence with motion: no Static baseline");

  std::set<std::string> ids;
  std::size_t gt_errors = 0, done = 0;
  auto last_log = std::chrono::steady_clock::now();
  for (const eval::IndexEntry* e : chosen) {
    eval::GroundTruth gt;
    try {
      gt = eval::read_ground_truth(index, *e);
      ev.add(eval::kGroundTruth, "ground-truth", gt, gt.joints);
    } catch (const std::exception& ex) {
      spdlog::error("evaluate: ground truth {}: {} (sequence left out)", e->id, ex.what());
      ++gt_errors;
      continue;
    }
    ids.insert(e->id);
    if (static_pose) ev.add(eval::kStatic, "none", gt, eval::Motion(gt.joints.size(), static_pose->first));
    for (PredMethod& m : preds) {
      const fs::path file = fs::path(m.dir) / (e->id + ".npy");
      std::string reason;
      if (!fs::exists(file)) {
        reason = "missing " + file.string();
      } else {
        try {
          ev.add(m.method, m.condition, gt, eval::read_motion(file.string(), e->n_frames));
          ++m.evaluated;
          continue;
        } catch (const std::exception& ex) {
          reason = ex.what();
        }
      }
      spdlog::error("evaluate: {}: {} (skipped)", m.method, reason);
      ev.skip(m.method, m.condition, gt, reason);
      ++m.skipped;
    }
    ++done;
    if (std::chrono::steady_clock::now() - last_log > std::chrono::seconds(2)) {
      spdlog::info("evaluate: {}/{} sequences", done, chosen.size());
      last_log = std::chrono::steady_clock::now();
    }
  }
  for (PredMethod& m : preds) {
    for (const auto& f : fs::directory_iterator(m.dir))
      if (f.path().extension() == ".npy" && !ids.count(f.path().stem().string())) m.extra.push_back(f.path().filename().string());
    std::sort(m.extra.begin(), m.extra.end());
    if (!m.extra.empty())
      spdlog::warn("evaluate: {}: {} prediction(s) not in the evaluated split ignored, e.g. {}", m.method, m.extra.size(),
                   m.extra.front());
  }
  ev.finalize();

  json meta;
  meta["tool"] = "primereach 0.1.0";
  meta["dataset"] = {{"path", fs::absolute(o.dataset).lexically_normal().string()},
                     {"checksum_sha256", eval::dataset_checksum(o.dataset)},
                     {"checksum_recipe", "cd DATASET && LC_ALL=C sha256sum index.json joints/*.npy | sha256sum"},
                     {"split", index.split_info},
                     {"sequences", index.sequences.size()},
                     {"evaluated_split", o.split},
                     {"evaluated", ids.size()},
                     {"without_motion", no_motion},
                     {"ground_truth_errors", gt_errors}};
  json methods = json::array();
  methods.push_back({{"method", eval::kGroundTruth}, {"condition", "ground-truth"}, {"pred", nullptr}, {"seed", nullptr}, {"evaluated", ids.size()}});
  if (static_pose) {
    json pose = json::array();
    for (const auto& j : static_pose->first) pose.push_back({j.x(), j.y(), j.z()});
    methods.push_back({{"method", eval::kStatic}, {"condition", "none"}, {"pred", nullptr}, {"seed", nullptr},
                       {"evaluated", ids.size()}, {"pose", pose}, {"pose_frames", static_pose->second},
                       {"definition", "per-joint mean of every training frame's canonical joints, held still"}});
  }
  for (const PredMethod& m : preds)
    methods.push_back({{"method", m.method}, {"condition", m.condition}, {"pred", fs::absolute(m.dir).lexically_normal().string()},
                       {"seed", m.seed}, {"evaluated", m.evaluated}, {"skipped", m.skipped}, {"extra", m.extra.size()},
                       {"extra_ids", std::vector<std::string>(m.extra.begin(), m.extra.begin() + std::min<std::size_t>(m.extra.size(), 50))}});
  meta["methods"] = methods;

  eval::Evaluation::MethodKey plot{eval::kGroundTruth, "ground-truth"};
  if (!preds.empty()) plot = {preds.back().method, preds.back().condition};
  if (!o.plot.empty()) {
    const auto ms = ev.methods();
    const auto it = std::find_if(ms.begin(), ms.end(), [&](const auto& k) { return k.method == o.plot; });
    if (it == ms.end()) throw CLI::ValidationError("--plot " + o.plot + ": no such method");
    plot = *it;
  }
  eval::write_report(ev, o.out, meta, plot);
  std::cout << ev.table_markdown() << std::flush;
  std::size_t skipped = gt_errors;
  for (const PredMethod& m : preds) skipped += m.skipped + m.extra.size();
  spdlog::info("evaluate: {} sequences, {} method(s) in {:.1f} s; wrote {}/metrics.json, table.{{md,csv,json,tex}}, "
               "sensitivity.{{csv,json,svg}}",
               ids.size(), ev.methods().size(),
               std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count(), o.out);
  if (skipped) spdlog::warn("evaluate: {} skipped or extra prediction(s); see metrics.json \"skipped\"", skipped);
  return o.strict && skipped ? kDataErr : kOk;
}

/// evaluate(), its errors logged and mapped to exit codes.
int evaluate_logged(const EvaluateOptions& o) {
  try {
    return evaluate(o);
  } catch (const CLI::ValidationError& e) {
    spdlog::error("evaluate: {}", e.what());
    return kUsage;
  } catch (const DataError& e) {
    spdlog::error("evaluate {}: {}", o.dataset, e.what());
    return kDataErr;
  } catch (const std::exception& e) {
    spdlog::error("evaluate {}: {}", o.dataset, e.what());
    return kSoftware;
  }
}

}  // namespace

int evaluate_dataset(const std::string& dataset, const std::string& out, const std::string& split,
                     const std::vector<Prediction>& predictions) {
  EvaluateOptions o;
  o.dataset = dataset;
  o.out = out;
  o.split = split;
  for (const Prediction& p : predictions) {
    o.preds.push_back(p.dir);
    o.methods.push_back(p.method);
    o.conditions.push_back(p.condition);
  }
  if (!predictions.empty()) o.plot = predictions.back().method;
  return evaluate_logged(o);
}

void add_evaluate(CLI::App& app, int& rc) {
  auto o = std::make_shared<EvaluateOptions>();
  auto* c = app.add_subcommand("evaluate", "Prime Success, Reach Success, Loc Err, Goal MPJPE, MPJPE, Foot Skating → tables");
  c->add_option("--dataset", o->dataset, "curated dataset folder (primereach curate --out)")->required();
  c->add_option("--pred", o->preds, "predictions folder: <id>.npy (N,22,3), canonical frame (repeatable)");
  c->add_option("--method", o->methods, "method name per --pred (default: the folder's name)");
  c->add_option("--condition", o->conditions, "table block per --pred: text | goal-pose | object-location | ...");
  c->add_option("--seed", o->seeds, "generation seed per --pred (default: PRED/generation.json's)");
  c->add_option("--out", o->out, "results folder to write")->required();
  c->add_option("--split", o->split, "which sequences to evaluate")->check(CLI::IsMember({"test", "train", "all"}))->capture_default_str();
  c->add_option("--theta0", o->theta0_deg, "head-ray pitch calibration in degrees (default: fitted on the training gaze)");
  c->add_option("--delta", o->params.prime_delta_m, "Prime Success distance δ (m)")->capture_default_str();
  c->add_option("--sigma", o->params.prime_sigma_s, "Prime Success window σ (s)")->capture_default_str();
  c->add_option("--tau", o->params.prime_tau_s, "Prime Success dwell τ (s)")->capture_default_str();
  c->add_flag("--require-onset", o->params.require_onset, "Prime Success also needs dist > δ the frame before");
  c->add_option("--reach", o->params.reach_m, "Reach Success distance (m)")->capture_default_str();
  c->add_option("--loc-err", o->params.loc_err_m, "Loc Err threshold on the final pelvis (m)")->capture_default_str();
  c->add_option("--plot", o->plot, "method drawn in sensitivity.svg (default: the last --pred, else Ground truth)");
  c->add_flag("--strict", o->strict, "exit 65 when any prediction is skipped, missing or extra");
  c->callback([o, &rc] { rc = evaluate_logged(*o); });
}

}  // namespace pr::cli
