#include "nodes/metrics.hpp"

#include <cmath>
#include <filesystem>
#include <fmt/format.h>
#include <iostream>

#include <spdlog/spdlog.h>

#include "nodes/dataset_writer.hpp"  // split_recordings
#include "nodes/eval/dataset_io.hpp"
#include "nodes/readers/paths.hpp"

namespace pr {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

eval::MetricParams metric_params(const Params& p) {
  eval::MetricParams m;
  m.prime_delta_m = p.real("delta", m.prime_delta_m);
  m.prime_sigma_s = p.real("sigma", m.prime_sigma_s);
  m.prime_tau_s = p.real("tau", m.prime_tau_s);
  m.reach_m = p.real("reach", m.reach_m);
  m.loc_err_m = p.real("loc_err", m.loc_err_m);
  m.require_onset = p.flag("require_onset", m.require_onset);
  return m;
}

}  // namespace

MetricsNode::MetricsNode(const Params& p)
    : out_(p.required("out")),
      pred_(p.str("pred", "")),
      condition_(p.str("condition", "unspecified")),
      split_(p.str("split", "test")),
      split_seed_(static_cast<std::uint64_t>(p.integer("split_seed", 0))),
      train_fraction_(p.real("train_fraction", 0.7)),
      print_(p.flag("print", true)),
      ev_(metric_params(p)) {
  method_ = p.str("method", pred_.empty() ? "" : recording_name(fs::absolute(pred_)));
  const std::string theta = p.str("theta0", "auto");
  if (theta != "auto") {
    try {
      theta0_deg_ = std::stod(theta);
    } catch (const std::exception&) {
      throw ConfigError("metrics: theta0 must be degrees or auto, not '" + theta + "'");
    }
  }
  if (split_ != "test" && split_ != "all") throw ConfigError("metrics: split must be test or all");
  if (!pred_.empty() && !fs::is_directory(pred_)) throw ConfigError("metrics: pred " + pred_ + " is not a folder");
  p.check_all_used(type());
}

void MetricsNode::process(const Envelope& in, Emitter& out) {
  if (in.type() == MsgType::kStreamInfo) {
    const auto& info = *in.get<StreamInfo>();
    recordings_[info.dataset].insert(info.recording);
  } else if (in.type() == MsgType::kSequence) {
    evaluate(*in.get<Sequence>());
  } else if (in.type() == MsgType::kGenerated) {
    const auto& g = *in.get<GeneratedSequence>();
    auto gt = ground_truth_.find(g.id);
    if (gt == ground_truth_.end()) early_[g.id].push_back(g);  // its sequence has not come yet
    else score(gt->second, g);
  }
  out.emit(in);
}

void MetricsNode::score(const eval::GroundTruth& gt, const GeneratedSequence& g) {
  generated_methods_.insert({g.method, g.condition});
  std::string problem;
  if (g.joints.size() != gt.joints.size())
    problem = fmt::format("{} frames, the sequence has {}", g.joints.size(), gt.joints.size());
  for (std::size_t f = 0; f < g.joints.size() && problem.empty(); ++f)
    for (int j = 0; j < kBodyJoints; ++j)
      if (!g.joints[f][j].allFinite()) {
        problem = fmt::format("frame {} joint {} is not finite", f, j);
        break;
      }
  if (problem.empty()) {
    ev_.add(g.method, g.condition, gt, g.joints);
    return;
  }
  spdlog::error("metrics: {}: generated sequence {}: {} (skipped)", g.method, g.id, problem);
  ev_.skip(g.method, g.condition, gt, "generated sequence " + g.id + ": " + problem);
  ++generated_skipped_[{g.method, g.condition}];
}

void MetricsNode::evaluate(const Sequence& s) {
  recordings_[s.dataset].insert(s.recording);
  if (s.n_frames < 2 || s.joints.size() != static_cast<std::size_t>(s.n_frames) + 2) return;  // no motion
  if (!s.canonical) {
    if (not_canonical_++ == 0) spdlog::warn("metrics: sequences are not canonical (no feature_encoder before): skipped");
    return;
  }
  eval::GroundTruth gt;
  gt.id = s.id;
  gt.dataset = s.dataset;
  gt.recording = s.recording;
  gt.action = to_string(s.event.action);
  gt.prime_frame = s.prime_frame;
  gt.target = s.event.target.center;
  gt.joints.assign(s.joints.begin() + 1, s.joints.end() - 1);  // frames s..e, as joints/<id>.npy
  std::string bytes;
  for (const auto& f : gt.joints)
    for (const auto& j : f)
      for (int k = 0; k < 3; ++k) {
        const float v = static_cast<float>(j[k]);
        bytes.append(reinterpret_cast<const char*>(&v), sizeof v);
      }
  joint_hashes_[s.id] = eval::sha256_hex(bytes);

  auto& pitch = pitch_[{s.dataset, s.recording}];
  for (std::size_t f = 0; f * 3 + 2 < s.gaze.size() && f < gt.joints.size(); ++f)
    if (auto a = eval::gaze_pitch_offset(gt.joints[f], Vec3(s.gaze[3 * f], s.gaze[3 * f + 1], s.gaze[3 * f + 2])))
      pitch.push_back(*a);

  ev_.add(eval::kGroundTruth, "ground-truth", gt, gt.joints);
  // Predictions from a generator node in the graph: those that came first, and later ones.
  if (auto early = early_.find(s.id); early != early_.end()) {
    for (const auto& g : early->second) score(gt, g);
    early_.erase(early);
  }
  ground_truth_.emplace(s.id, gt);
  if (pred_.empty()) return;
  const fs::path file = fs::path(pred_) / (s.id + ".npy");
  try {
    if (!fs::exists(file)) throw std::runtime_error("missing " + file.string());
    ev_.add(method_, condition_, gt, eval::read_motion(file.string(), s.n_frames));
  } catch (const std::exception& e) {
    spdlog::error("metrics: {}: {} (skipped)", method_, e.what());
    ev_.skip(method_, condition_, gt, e.what());
    ++skipped_;
  }
}

void MetricsNode::finish(Emitter& out) {
  for (const auto& [id, gs] : early_)
    spdlog::error("metrics: {} generated motion{} for '{}', which is not a sequence of this run (ignored)", gs.size(),
                  gs.size() == 1 ? "" : "s", id);
  // The dataset_writer's split, by recording.
  std::map<std::string, std::map<std::string, std::string>> split;
  for (const auto& [d, recs] : recordings_)
    split[d] = split_recordings({recs.begin(), recs.end()}, split_seed_, train_fraction_);
  auto side = [&](const std::string& d, const std::string& r) { return split[d][r]; };
  if (split_ == "test") ev_.keep_only([&](const std::string& d, const std::string& r) { return side(d, r) == "test"; });

  std::map<std::string, eval::Theta0> per;
  eval::Theta0 fallback;
  if (theta0_deg_) {
    fallback = {*theta0_deg_ * M_PI / 180, "option", 0};
  } else {
    std::map<std::string, std::vector<double>> by_dataset;
    std::vector<double> all;
    for (const auto& [key, v] : pitch_)
      if (side(key.first, key.second) == "train") {
        by_dataset[key.first].insert(by_dataset[key.first].end(), v.begin(), v.end());
        all.insert(all.end(), v.begin(), v.end());
      }
    for (const auto& [d, v] : by_dataset)
      if (!v.empty()) per[d] = {eval::median(v), "fitted", v.size()};
    if (!all.empty()) fallback = {eval::median(all), "pooled", all.size()};
  }
  ev_.set_theta0(per, fallback);
  ev_.finalize();

  std::string listing;  // id order, as the dataset's joints/ folder
  for (const auto& [id, h] : joint_hashes_) listing += h + "  " + id + "\n";
  json meta;
  meta["tool"] = "primereach 0.1.0 (metrics node)";
  meta["dataset"] = {{"checksum_sha256", eval::sha256_hex(listing)},
                     {"checksum_recipe", "SHA-256 of the lines '<sha256 of the float32 joints of frames s..e>  <id>' in id order"},
                     {"split", {{"split_seed", split_seed_}, {"train_fraction", train_fraction_}}},
                     {"evaluated_split", split_},
                     {"sequences_with_motion", joint_hashes_.size()}};
  json methods = json::array({{{"method", eval::kGroundTruth}, {"condition", "ground-truth"}, {"pred", nullptr}}});
  if (!pred_.empty())
    methods.push_back({{"method", method_}, {"condition", condition_}, {"pred", fs::absolute(pred_).lexically_normal().string()},
                       {"skipped", skipped_}});
  for (const auto& k : generated_methods_) {
    const auto skipped = generated_skipped_.find(k);
    methods.push_back({{"method", k.method},
                       {"condition", k.condition},
                       {"pred", "generator node"},
                       {"skipped", skipped == generated_skipped_.end() ? 0 : skipped->second}});
  }
  meta["methods"] = methods;
  eval::Evaluation::MethodKey plot{eval::kGroundTruth, "ground-truth"};
  if (!pred_.empty()) plot = {method_, condition_};
  else if (!generated_methods_.empty()) plot = *generated_methods_.begin();
  eval::write_report(ev_, out_, meta, plot);
  if (print_) std::cout << ev_.table_markdown() << std::flush;
  spdlog::info("metrics: results written to {}", out_);
}

}  // namespace pr
