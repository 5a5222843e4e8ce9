#include "nodes/eval/evaluation.hpp"

#include <openssl/evp.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>
#include <stdexcept>

#include <fmt/format.h>

#include "nodes/io/atomic_file.hpp"
#include "nodes/io/markup.hpp"

namespace pr::eval {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

constexpr double kRadToDeg = 180.0 / M_PI;

// Block order of the paper's table; unknown conditions come after, in order of appearance.
int condition_rank(const std::string& c) {
  static const std::vector<std::string> order = {"ground-truth", "none", "text", "goal-pose", "object-location"};
  const auto it = std::find(order.begin(), order.end(), c);
  return it == order.end() ? static_cast<int>(order.size()) : static_cast<int>(it - order.begin());
}

double delta_at(int i) { return i * 0.01; }

json optional_json(const std::optional<double>& v) { return v ? json(*v) : json(nullptr); }

std::string fixed2(double v) { return fmt::format("{:.2f}", v); }
std::string fixed2(const std::optional<double>& v) { return v ? fixed2(*v) : "--"; }

std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string q = "\"";
  for (char c : s) q += c == '"' ? std::string("\"\"") : std::string(1, c);
  return q + "\"";
}

std::string csv_number(double v) { return fmt::format("{:.9g}", v); }
std::string csv_number(const std::optional<double>& v) { return v ? csv_number(*v) : ""; }

std::string latex_escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': case '%': case '$': case '#': case '_': case '{': case '}': out += '\\'; out += c; break;
      case '~': out += "\\textasciitilde{}"; break;
      case '^': out += "\\textasciicircum{}"; break;
      case '\\': out += "\\textbackslash{}"; break;
      default: out += c;
    }
  }
  return out;
}

}  // namespace

std::string condition_title(const std::string& c) {
  if (c == "ground-truth") return "Ground truth";
  if (c == "none") return "No condition";
  if (c == "text") return "Text";
  if (c == "goal-pose") return "+ Initial State & Goal Pose";
  if (c == "object-location") return "+ Initial State & Object Loc.";
  return c;
}

double median(std::vector<double> v) {
  if (v.empty()) return std::numeric_limits<double>::quiet_NaN();
  const std::size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
  const double hi = v[mid];
  if (v.size() % 2) return hi;
  const double lo = *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid));
  return 0.5 * (lo + hi);
}

Evaluation::Evaluation(MetricParams params) : params_(params) {}

void Evaluation::add(const std::string& method, const std::string& condition, const GroundTruth& gt,
                     const Motion& pred) {
  if (finalized_) throw std::logic_error("Evaluation::add after finalize");
  if (pred.size() != gt.joints.size() || pred.size() < 2)
    throw std::invalid_argument(gt.id + ": prediction has " + std::to_string(pred.size()) + " frames, expected " +
                                std::to_string(gt.joints.size()));
  Row r;
  r.key = {method, condition};
  r.id = gt.id;
  r.dataset = gt.dataset;
  r.recording = gt.recording;
  r.action = gt.action;
  r.prime_frame = gt.prime_frame;
  r.n_frames = static_cast<int>(pred.size());
  r.target = gt.target;
  r.m.reach_success = reach_success(pred, gt.target, params_);
  r.m.loc_err = location_error(pred, gt.joints, params_);
  r.m.goal_mpjpe = goal_mpjpe(pred, gt.joints);
  r.m.mpjpe = mpjpe(pred, gt.joints);
  r.m.foot_skating = foot_skating(pred, params_);
  r.m.max_joint_jump = largest_joint_jump(pred);
  r.m.flip_frames = single_frame_flips(pred);
  const HeadRays raw = head_rays(pred, 0);
  r.head = raw.origin;
  r.forward0 = raw.forward;
  r.left.reserve(pred.size());
  for (const BodyPose& p : pred) r.left.push_back(head_left(p));
  if (std::find(order_.begin(), order_.end(), r.key) == order_.end()) order_.push_back(r.key);
  rows_.push_back(std::move(r));
}

void Evaluation::skip(const std::string& method, const std::string& condition, const GroundTruth& gt,
                      const std::string& reason) {
  const MethodKey key{method, condition};
  if (std::find(order_.begin(), order_.end(), key) == order_.end()) order_.push_back(key);
  skips_.push_back({key, gt.id, gt.dataset, gt.recording, reason});
}

void Evaluation::keep_only(const std::function<bool(const std::string&, const std::string&)>& keep) {
  if (finalized_) throw std::logic_error("Evaluation::keep_only after finalize");
  std::erase_if(rows_, [&](const Row& r) { return !keep(r.dataset, r.recording); });
  std::erase_if(skips_, [&](const Skip& s) { return !keep(s.dataset, s.recording); });
}

void Evaluation::set_theta0(std::map<std::string, Theta0> per_dataset, Theta0 fallback) {
  theta0_ = std::move(per_dataset);
  theta0_fallback_ = std::move(fallback);
}

const Theta0& Evaluation::theta0(const std::string& dataset) const {
  const auto it = theta0_.find(dataset);
  return it == theta0_.end() ? theta0_fallback_ : it->second;
}

void Evaluation::finalize() {
  if (finalized_) return;
  finalized_ = true;
  const bool pooled = datasets().size() > 1;
  // Rows in table order, then by dataset and id: the same files whatever order sequences came in.
  const std::vector<MethodKey> order = methods();
  auto rank = [&](const MethodKey& k) { return std::find(order.begin(), order.end(), k) - order.begin(); };
  std::sort(rows_.begin(), rows_.end(), [&](const Row& a, const Row& b) {
    return std::make_tuple(rank(a.key), a.dataset, a.id) < std::make_tuple(rank(b.key), b.dataset, b.id);
  });
  std::sort(skips_.begin(), skips_.end(), [&](const Skip& a, const Skip& b) {
    return std::make_tuple(rank(a.key), a.dataset, a.id) < std::make_tuple(rank(b.key), b.dataset, b.id);
  });
  for (Row& r : rows_) {
    const double theta = theta0(r.dataset).rad;
    HeadRays rays;
    rays.origin = r.head;
    rays.forward.reserve(r.forward0.size());
    for (std::size_t i = 0; i < r.forward0.size(); ++i)
      rays.forward.push_back(theta == 0 ? r.forward0[i] : Eigen::AngleAxisd(theta, r.left[i]) * r.forward0[i]);
    const PrimeTrace trace = prime_trace(rays, r.target, params_.fps);
    r.m.prime_success = prime_success(trace, r.prime_frame, params_);
    r.sweep.assign(kSweepSigmas.size(), std::vector<bool>(kSweepDeltas, false));
    MetricParams p = params_;
    for (std::size_t s = 0; s < kSweepSigmas.size(); ++s) {
      p.prime_sigma_s = kSweepSigmas[s];
      for (int d = 0; d < kSweepDeltas; ++d) {
        p.prime_delta_m = delta_at(d);
        r.sweep[s][d] = prime_success(trace, r.prime_frame, p);
      }
    }
    // The geometry is no longer needed.
    std::vector<Vec3>().swap(r.head);
    std::vector<Vec3>().swap(r.left);
    std::vector<Vec3>().swap(r.forward0);
  }
  // Sums per (method, dataset), then means.
  struct Sum {
    std::size_t n = 0, skipped = 0, n_fs = 0, prime = 0, reach = 0, loc = 0;
    double goal = 0, mpjpe = 0, fs = 0, jump = 0;
    long frames = 0, flips = 0;
    std::vector<std::vector<std::size_t>> sweep =
        std::vector<std::vector<std::size_t>>(kSweepSigmas.size(), std::vector<std::size_t>(kSweepDeltas, 0));
  };
  std::map<std::pair<MethodKey, std::string>, Sum> sums;
  for (const MethodKey& k : order_)
    for (const std::string& d : aggregate_datasets()) sums[{k, d}];
  auto targets = [&](const MethodKey& k, const std::string& d) {
    std::vector<Sum*> out = {&sums[{k, d}]};
    if (pooled) out.push_back(&sums[{k, "all"}]);
    return out;
  };
  for (const Row& r : rows_)
    for (Sum* s : targets(r.key, r.dataset)) {
      ++s->n;
      s->prime += r.m.prime_success;
      s->reach += r.m.reach_success;
      s->loc += r.m.loc_err;
      s->goal += r.m.goal_mpjpe;
      s->mpjpe += r.m.mpjpe;
      s->jump = std::max(s->jump, r.m.max_joint_jump);
      s->frames += r.n_frames;
      s->flips += r.m.flip_frames;
      if (r.m.foot_skating) {
        ++s->n_fs;
        s->fs += *r.m.foot_skating;
      }
      for (std::size_t a = 0; a < kSweepSigmas.size(); ++a)
        for (int d = 0; d < kSweepDeltas; ++d) s->sweep[a][d] += r.sweep[a][d];
    }
  for (const Skip& k : skips_)
    for (Sum* s : targets(k.key, k.dataset)) ++s->skipped;
  for (const auto& [key, s] : sums) {
    Aggregate a;
    a.n = s.n;
    a.skipped = s.skipped;
    a.n_foot_skating = s.n_fs;
    const double n = static_cast<double>(std::max<std::size_t>(s.n, 1));
    a.prime_success = 100.0 * static_cast<double>(s.prime) / n;
    a.reach_success = 100.0 * static_cast<double>(s.reach) / n;
    a.loc_err = 100.0 * static_cast<double>(s.loc) / n;
    a.goal_mpjpe = s.goal / n;
    a.mpjpe = s.mpjpe / n;
    a.max_joint_jump = s.jump;
    a.flip_frames = s.frames > 0 ? 100.0 * static_cast<double>(s.flips) / static_cast<double>(s.frames) : 0;
    if (s.n_fs) a.foot_skating = s.fs / static_cast<double>(s.n_fs);
    a.sweep.assign(kSweepSigmas.size(), std::vector<double>(kSweepDeltas, 0));
    for (std::size_t i = 0; i < kSweepSigmas.size(); ++i)
      for (int d = 0; d < kSweepDeltas; ++d) a.sweep[i][d] = 100.0 * static_cast<double>(s.sweep[i][d]) / n;
    aggregates_[key] = std::move(a);
  }
}

std::vector<Evaluation::MethodKey> Evaluation::methods() const {
  // Blocks by the paper's condition order, unknown conditions by first appearance; rows as added.
  auto block = [&](const MethodKey& k) {
    const auto first = std::find_if(order_.begin(), order_.end(), [&](const MethodKey& o) { return o.condition == k.condition; });
    return std::make_pair(condition_rank(k.condition), first - order_.begin());
  };
  std::vector<MethodKey> out = order_;
  std::stable_sort(out.begin(), out.end(), [&](const MethodKey& a, const MethodKey& b) { return block(a) < block(b); });
  return out;
}

std::vector<std::string> Evaluation::datasets() const {
  std::set<std::string> s;
  for (const Row& r : rows_) s.insert(r.dataset);
  for (const Skip& k : skips_) s.insert(k.dataset);
  return {s.begin(), s.end()};
}

std::vector<std::string> Evaluation::aggregate_datasets() const {
  std::vector<std::string> d = datasets();
  if (d.size() > 1) d.push_back("all");
  return d;
}

const Evaluation::Aggregate* Evaluation::aggregate(const MethodKey& m, const std::string& dataset) const {
  const auto it = aggregates_.find({m, dataset});
  return it == aggregates_.end() ? nullptr : &it->second;
}

json Evaluation::per_sequence_json() const {
  json out = json::array();
  for (const Row& r : rows_)
    out.push_back({{"method", r.key.method},
                   {"condition", r.key.condition},
                   {"id", r.id},
                   {"dataset", r.dataset},
                   {"action", r.action},
                   {"n_frames", r.n_frames},
                   {"prime_frame", r.prime_frame},
                   {"prime_success", r.m.prime_success ? 1 : 0},
                   {"reach_success", r.m.reach_success ? 1 : 0},
                   {"loc_err", r.m.loc_err ? 1 : 0},
                   {"goal_mpjpe", r.m.goal_mpjpe},
                   {"mpjpe", r.m.mpjpe},
                   {"foot_skating", optional_json(r.m.foot_skating)},
                   {"max_joint_jump", r.m.max_joint_jump},
                   {"flip_frames", r.m.flip_frames}});
  return out;
}

json Evaluation::aggregate_json() const {
  json out = json::array();
  for (const MethodKey& k : methods())
    for (const std::string& d : aggregate_datasets()) {
      const Aggregate* a = aggregate(k, d);
      if (!a || (a->n == 0 && a->skipped == 0)) continue;
      out.push_back({{"method", k.method},
                     {"condition", k.condition},
                     {"dataset", d},
                     {"n", a->n},
                     {"skipped", a->skipped},
                     {"prime_success", a->prime_success},
                     {"reach_success", a->reach_success},
                     {"goal_mpjpe", a->goal_mpjpe},
                     {"loc_err", a->loc_err},
                     {"mpjpe", a->mpjpe},
                     {"foot_skating", optional_json(a->foot_skating)},
                     {"n_foot_skating", a->n_foot_skating},
                     {"max_joint_jump", a->max_joint_jump},
                     {"flip_frames", a->flip_frames}});
    }
  return out;
}

json Evaluation::skipped_json() const {
  json out = json::array();
  for (const Skip& s : skips_)
    out.push_back({{"method", s.key.method}, {"condition", s.key.condition}, {"id", s.id}, {"dataset", s.dataset},
                   {"reason", s.reason}});
  return out;
}

json thresholds_to_json(const MetricParams& p) {
  return {{"fps", p.fps},
          {"prime_delta_m", p.prime_delta_m},
          {"prime_tau_s", p.prime_tau_s},
          {"prime_sigma_s", p.prime_sigma_s},
          {"prime_decel_epsilon_rad_s", p.decel_epsilon},
          {"prime_require_onset", p.require_onset},
          {"reach_m", p.reach_m},
          {"loc_err_m", p.loc_err_m},
          {"foot_contact_height_m", p.contact_height_m},
          {"foot_skate_speed_mps", p.skate_speed_mps}};
}

MetricParams thresholds_from_json(const json& t) {
  MetricParams p;
  p.fps = t.value("fps", p.fps);
  p.prime_delta_m = t.value("prime_delta_m", p.prime_delta_m);
  p.prime_tau_s = t.value("prime_tau_s", p.prime_tau_s);
  p.prime_sigma_s = t.value("prime_sigma_s", p.prime_sigma_s);
  p.decel_epsilon = t.value("prime_decel_epsilon_rad_s", p.decel_epsilon);
  p.require_onset = t.value("prime_require_onset", p.require_onset);
  p.reach_m = t.value("reach_m", p.reach_m);
  p.loc_err_m = t.value("loc_err_m", p.loc_err_m);
  p.contact_height_m = t.value("foot_contact_height_m", p.contact_height_m);
  p.skate_speed_mps = t.value("foot_skate_speed_mps", p.skate_speed_mps);
  return p;
}

json Evaluation::thresholds_json() const { return thresholds_to_json(params_); }

json Evaluation::theta0_json() const {
  json out = json::object();
  for (const std::string& d : datasets()) {
    const Theta0& t = theta0(d);
    out[d] = {{"rad", t.rad}, {"deg", t.rad * kRadToDeg}, {"source", t.source}, {"gaze_frames", t.frames}};
  }
  return out;
}

std::string Evaluation::per_sequence_csv() const {
  std::string s =
      "method,condition,dataset,id,action,n_frames,prime_frame,prime_success,reach_success,loc_err,goal_mpjpe,mpjpe,"
      "foot_skating,max_joint_jump,flip_frames\n";
  for (const Row& r : rows_)
    s += fmt::format("{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}\n", csv_field(r.key.method), csv_field(r.key.condition),
                     csv_field(r.dataset), csv_field(r.id), r.action, r.n_frames, r.prime_frame,
                     r.m.prime_success ? 1 : 0, r.m.reach_success ? 1 : 0, r.m.loc_err ? 1 : 0,
                     csv_number(r.m.goal_mpjpe), csv_number(r.m.mpjpe), csv_number(r.m.foot_skating),
                     csv_number(r.m.max_joint_jump), r.m.flip_frames);
  return s;
}

std::string Evaluation::table_markdown() const {
  std::string s;
  for (const std::string& d : datasets()) {
    const Theta0& t = theta0(d);
    s += fmt::format("#### {} (θ₀ = {:.1f}°, {})\n\n", d, t.rad * kRadToDeg, t.source);
    s += "| Condition | Method | Prime Success ↑ | Reach Success ↑ | Goal MPJPE ↓ | Loc Err ↓ | MPJPE ↓ | Foot Skating ↓ | Max Jump (ours) ↓ | Flips (ours) ↓ | n |\n";
    s += "|---|---|---|---|---|---|---|---|---|---|---|\n";
    std::string last;
    for (const MethodKey& k : methods()) {
      const Aggregate* a = aggregate(k, d);
      if (!a || (a->n == 0 && a->skipped == 0)) continue;
      const std::string cond = k.condition == last ? "" : condition_title(k.condition);
      last = k.condition;
      const std::string method = a->skipped ? fmt::format("{} ({} skipped)", k.method, a->skipped) : k.method;
      if (a->n == 0) {
        s += fmt::format("| {} | {} | -- | -- | -- | -- | -- | -- | -- | -- | 0 |\n", cond, method);
        continue;
      }
      s += fmt::format("| {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n", cond, method,
                       fixed2(a->prime_success), fixed2(a->reach_success), fixed2(a->goal_mpjpe), fixed2(a->loc_err),
                       fixed2(a->mpjpe), fixed2(a->foot_skating), fixed2(a->max_joint_jump), fixed2(a->flip_frames), a->n);
    }
    s += "\n";
  }
  s += "Prime Success, Reach Success and Loc Err in %; Goal MPJPE and MPJPE in m; Foot Skating as a ratio "
       "(-- where the feet never move); Max Jump (ours, not the paper's) in m: the largest frame-to-frame "
       "displacement of any joint over the sequences; Flips (ours) in % of frames: a joint over 0.25 m from both "
       "neighbouring frames, which are close to each other.\n\n";
  return s;
}

std::string Evaluation::table_csv() const {
  std::string s =
      "condition,method,dataset,n,skipped,prime_success,reach_success,goal_mpjpe,loc_err,mpjpe,foot_skating,"
      "max_joint_jump,flip_frames\n";
  for (const json& a : aggregate_json())
    s += fmt::format("{},{},{},{},{},{},{},{},{},{},{},{},{}\n", csv_field(a["condition"].get<std::string>()),
                     csv_field(a["method"].get<std::string>()), csv_field(a["dataset"].get<std::string>()),
                     a["n"].get<std::size_t>(), a["skipped"].get<std::size_t>(),
                     csv_number(a["prime_success"].get<double>()), csv_number(a["reach_success"].get<double>()),
                     csv_number(a["goal_mpjpe"].get<double>()), csv_number(a["loc_err"].get<double>()),
                     csv_number(a["mpjpe"].get<double>()),
                     a["foot_skating"].is_null() ? std::string() : csv_number(a["foot_skating"].get<double>()),
                     csv_number(a["max_joint_jump"].get<double>()), csv_number(a["flip_frames"].get<double>()));
  return s;
}

std::string Evaluation::table_latex() const {
  const std::vector<std::string> ds = datasets();
  std::string s = "% primereach evaluate — needs \\usepackage{booktabs,multirow}\n";
  s += "\\begin{tabular}{ll" + std::string(7 * ds.size(), 'c') + "}\n\\toprule\n & ";
  for (std::size_t i = 0; i < ds.size(); ++i) s += fmt::format(" & \\multicolumn{{7}}{{c}}{{{}}}", latex_escape(ds[i]));
  s += " \\\\\n";
  for (std::size_t i = 0; i < ds.size(); ++i) s += fmt::format("\\cmidrule(lr){{{}-{}}}", 3 + 7 * i, 9 + 7 * i);
  s += "\nCondition & Method";
  for (std::size_t i = 0; i < ds.size(); ++i)
    s += " & Prime Success $\\uparrow$ & Reach Success $\\uparrow$ & Goal MPJPE $\\downarrow$ & Loc Err $\\downarrow$ & "
         "MPJPE $\\downarrow$ & Foot Skating $\\downarrow$ & Max Jump (ours) $\\downarrow$";
  s += " \\\\\n";
  const std::vector<MethodKey> ms = methods();
  for (std::size_t i = 0; i < ms.size(); ++i) {
    const bool first = i == 0 || ms[i - 1].condition != ms[i].condition;
    if (first) {
      std::size_t count = 0;
      while (i + count < ms.size() && ms[i + count].condition == ms[i].condition) ++count;
      s += "\\midrule\n";
      s += count > 1 ? fmt::format("\\multirow{{{}}}{{*}}{{{}}}", count, latex_escape(condition_title(ms[i].condition)))
                     : latex_escape(condition_title(ms[i].condition));
    }
    s += " & " + latex_escape(ms[i].method);
    for (const std::string& d : ds) {
      const Aggregate* a = aggregate(ms[i], d);
      if (!a || a->n == 0) {
        s += " & -- & -- & -- & -- & -- & -- & --";
        continue;
      }
      s += fmt::format(" & {} & {} & {} & {} & {} & {} & {}", fixed2(a->prime_success), fixed2(a->reach_success),
                       fixed2(a->goal_mpjpe), fixed2(a->loc_err), fixed2(a->mpjpe), fixed2(a->foot_skating),
                       fixed2(a->max_joint_jump));
    }
    s += " \\\\\n";
  }
  s += "\\bottomrule\n\\end{tabular}\n";
  return s;
}

std::string Evaluation::sensitivity_csv() const {
  std::string s = "method,condition,dataset,sigma_s,delta_m,prime_success\n";
  for (const MethodKey& k : methods())
    for (const std::string& d : aggregate_datasets()) {
      const Aggregate* a = aggregate(k, d);
      if (!a || a->n == 0) continue;
      for (std::size_t i = 0; i < kSweepSigmas.size(); ++i)
        for (int j = 0; j < kSweepDeltas; ++j)
          s += fmt::format("{},{},{},{},{:.2f},{}\n", csv_field(k.method), csv_field(k.condition), csv_field(d),
                           kSweepSigmas[i], delta_at(j), csv_number(a->sweep[i][j]));
    }
  return s;
}

json Evaluation::sensitivity_json() const {
  json deltas = json::array();
  for (int j = 0; j < kSweepDeltas; ++j) deltas.push_back(delta_at(j));
  json out = {{"sigma_s", kSweepSigmas}, {"delta_m", deltas}, {"curves", json::array()}};
  for (const MethodKey& k : methods())
    for (const std::string& d : aggregate_datasets()) {
      const Aggregate* a = aggregate(k, d);
      if (!a || a->n == 0) continue;
      out["curves"].push_back(
          {{"method", k.method}, {"condition", k.condition}, {"dataset", d}, {"n", a->n}, {"prime_success", a->sweep}});
    }
  return out;
}

std::string Evaluation::sensitivity_svg(const MethodKey& m) const {
  // One 440×330 panel per dataset: δ (0..1 m) on x, Prime Success (0..100 %) on y.
  const std::vector<std::string> ds = datasets();
  const double pw = 440, ph = 330, left = 60, right = 110, top = 40, bottom = 50;
  const double plot_w = pw - left - right, plot_h = ph - top - bottom;
  static const char* colors[] = {"#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"};
  std::string s = fmt::format(
      "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{}\" height=\"{}\" font-family=\"sans-serif\" "
      "font-size=\"12\">\n<rect width=\"100%\" height=\"100%\" fill=\"white\"/>\n",
      pw * static_cast<double>(std::max<std::size_t>(ds.size(), 1)), ph);
  for (std::size_t p = 0; p < ds.size(); ++p) {
    const double ox = pw * static_cast<double>(p);
    auto x = [&](double delta) { return ox + left + delta * plot_w; };
    auto y = [&](double pct) { return top + plot_h * (1 - pct / 100); };
    const Aggregate* a = aggregate(m, ds[p]);
    s += fmt::format("<text x=\"{}\" y=\"22\" font-size=\"14\">{} — {} (n = {})</text>\n", ox + left,
                     escape_markup(m.method), escape_markup(ds[p]), a ? a->n : 0);
    s += fmt::format("<rect x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" fill=\"none\" stroke=\"black\"/>\n", x(0),
                     y(100), plot_w, plot_h);
    for (int t = 0; t <= 5; ++t) {
      const double v = t * 0.2, pct = t * 20.0;
      s += fmt::format("<line x1=\"{0}\" y1=\"{1}\" x2=\"{0}\" y2=\"{2}\" stroke=\"#ddd\"/>"
                       "<text x=\"{0}\" y=\"{3}\" text-anchor=\"middle\">{4:.1f}</text>\n",
                       x(v), y(0), y(100), y(0) + 16, v);
      s += fmt::format("<line x1=\"{0}\" y1=\"{1}\" x2=\"{2}\" y2=\"{1}\" stroke=\"#ddd\"/>"
                       "<text x=\"{3}\" y=\"{4}\" text-anchor=\"end\">{5:.0f}</text>\n",
                       x(0), y(pct), x(1), x(0) - 5, y(pct) + 4, pct);
    }
    s += fmt::format("<line x1=\"{0}\" y1=\"{1}\" x2=\"{0}\" y2=\"{2}\" stroke=\"#888\" stroke-dasharray=\"4 3\"/>\n",
                     x(params_.prime_delta_m), y(0), y(100));
    s += fmt::format("<text x=\"{}\" y=\"{}\" text-anchor=\"middle\">δ (m)</text>\n", x(0.5), ph - 10);
    s += fmt::format("<text x=\"{0}\" y=\"{1}\" text-anchor=\"middle\" transform=\"rotate(-90 {0} {1})\">Prime "
                     "Success (%)</text>\n",
                     ox + 18, y(50));
    if (!a || a->n == 0) continue;
    for (std::size_t i = 0; i < kSweepSigmas.size(); ++i) {
      std::string pts;
      for (int j = 0; j < kSweepDeltas; ++j) pts += fmt::format("{:.1f},{:.1f} ", x(delta_at(j)), y(a->sweep[i][j]));
      s += fmt::format("<polyline fill=\"none\" stroke=\"{}\" stroke-width=\"1.8\" points=\"{}\"/>\n", colors[i % 6],
                       pts);
      const double ly = top + 10 + 18 * static_cast<double>(i);
      s += fmt::format("<line x1=\"{0}\" y1=\"{1}\" x2=\"{2}\" y2=\"{1}\" stroke=\"{3}\" stroke-width=\"2\"/>"
                       "<text x=\"{4}\" y=\"{5}\">σ = {6:g} s</text>\n",
                       x(1) + 10, ly, x(1) + 30, colors[i % 6], x(1) + 35, ly + 4, kSweepSigmas[i]);
    }
  }
  s += "</svg>\n";
  return s;
}

void write_report(const Evaluation& e, const std::string& out, const json& meta, const Evaluation::MethodKey& plot) {
  const std::string staging = staging_folder_for(out);
  std::error_code ec;
  fs::remove_all(staging, ec);
  fs::create_directories(staging);
  try {
    auto put = [&](const char* name, const std::string& text) { write_file_atomic((fs::path(staging) / name).string(), text); };
    json metrics = meta;
    metrics["units"] = {{"prime_success", "%"}, {"reach_success", "%"}, {"loc_err", "% (aggregate), 0/1 (per sequence)"},
                        {"goal_mpjpe", "m"}, {"mpjpe", "m"}, {"foot_skating", "ratio; null where the feet never move"},
                        {"max_joint_jump", "m; ours, not the paper's: the largest frame-to-frame joint displacement "
                                           "(aggregate: the largest over the sequences)"},
                        {"flip_frames", "ours, not the paper's: frames where a joint is over 0.25 m from both "
                                        "neighbouring frames, which are close to each other (per sequence: a count; "
                                        "aggregate: % of all frames)"}};
    metrics["thresholds"] = e.thresholds_json();
    metrics["theta0"] = e.theta0_json();
    metrics["aggregate"] = e.aggregate_json();
    metrics["skipped"] = e.skipped_json();
    metrics["per_sequence"] = e.per_sequence_json();
    put("metrics.json", metrics.dump(1) + "\n");
    put("per_sequence.csv", e.per_sequence_csv());
    put("table.md", e.table_markdown());
    put("table.csv", e.table_csv());
    put("table.json", json{{"thresholds", e.thresholds_json()}, {"theta0", e.theta0_json()}, {"rows", e.aggregate_json()}}.dump(1) + "\n");
    put("table.tex", e.table_latex());
    put("sensitivity.csv", e.sensitivity_csv());
    put("sensitivity.json", e.sensitivity_json().dump() + "\n");
    put("sensitivity.svg", e.sensitivity_svg(plot));
    replace_folder(staging, out);
  } catch (...) {
    fs::remove_all(staging, ec);
    throw;
  }
}

std::string sha256_hex(const std::string& bytes) {
  unsigned char md[EVP_MAX_MD_SIZE];
  unsigned int len = 0;
  if (EVP_Digest(bytes.data(), bytes.size(), md, &len, EVP_sha256(), nullptr) != 1)
    throw std::runtime_error("sha256 failed");
  std::string hex;
  for (unsigned int i = 0; i < len; ++i) hex += fmt::format("{:02x}", md[i]);
  return hex;
}

namespace {
std::string sha256_file(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  if (!in) throw std::runtime_error(p.string() + ": cannot read");
  std::ostringstream buf;
  buf << in.rdbuf();
  return sha256_hex(buf.str());
}
}  // namespace

std::string dataset_checksum(const std::string& dir) {
  std::vector<std::string> names;
  if (fs::is_directory(fs::path(dir) / "joints"))
    for (const auto& e : fs::directory_iterator(fs::path(dir) / "joints"))
      if (e.path().extension() == ".npy") names.push_back("joints/" + e.path().filename().string());
  std::sort(names.begin(), names.end());  // bytewise, as LC_ALL=C globbing
  names.insert(names.begin(), "index.json");
  std::string listing;
  for (const std::string& n : names) listing += sha256_file(fs::path(dir) / n) + "  " + n + "\n";
  return sha256_hex(listing);
}

}  // namespace pr::eval
