// The viewer page's data and HTML (see view_page.hpp for the format and the bad-input rules).
#include "viewer/view_page.hpp"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <stdexcept>

#include <fmt/format.h>
#include <spdlog/spdlog.h>
#include <zlib.h>

#include "nodes/eval/dataset_io.hpp"
#include "nodes/eval/evaluation.hpp"
#include "nodes/eval/motion_metrics.hpp"
#include "nodes/io/atomic_file.hpp"
#include "nodes/io/csv.hpp"  // DataError
#include "nodes/io/npy.hpp"
#include "nodes/io/markup.hpp"
#include "nodes/readers/paths.hpp"
#include "viewer/page_assets.hpp"

namespace pr::viewer {
namespace fs = std::filesystem;
using json = nlohmann::json;

namespace {

constexpr const char* kDataMarker = "<!--PR_DATA-->";
constexpr const char* kScriptMarker = "<!--PR_SCRIPT-->";
constexpr const char* kTitleMarker = "<!--PR_TITLE-->";
constexpr const char* kPredCondition = "view";  // the Evaluation's table block; not shown
constexpr std::size_t kMotionChannels = kBodyJoints * 3 + 3;  // joints, then the head ray

/// Per-frame int16 values (frame-major, `channels` a frame) → base64 of zlib (RFC 1950) of the
/// residual planes; see view_page.hpp. Arithmetic is mod 2¹⁶, so decoding is exact.
std::string pack_channels(const std::vector<std::int16_t>& values, std::size_t channels) {
  const std::size_t n = channels ? values.size() / channels : 0, count = n * channels;
  std::string planes(2 * count, '\0');
  std::size_t i = 0;
  for (std::size_t c = 0; c < channels; ++c)
    for (std::size_t t = 0; t < n; ++t, ++i) {
      const auto v = [&](std::size_t k) { return static_cast<std::uint16_t>(values[k * channels + c]); };
      const std::uint16_t pred = t == 0 ? 0 : t == 1 ? v(0) : static_cast<std::uint16_t>(2 * v(t - 1) - v(t - 2));
      const auto r = static_cast<std::uint16_t>(v(t) - pred);
      planes[i] = static_cast<char>(r & 0xff);
      planes[count + i] = static_cast<char>(r >> 8);
    }
  uLongf size = compressBound(planes.size());
  std::string z(size, '\0');
  if (compress2(reinterpret_cast<Bytef*>(z.data()), &size, reinterpret_cast<const Bytef*>(planes.data()), planes.size(),
                Z_DEFAULT_COMPRESSION) != Z_OK)  // level 6: level 9 is 2% smaller, 2.5× slower
    throw std::runtime_error("viewer page: zlib compress2 failed");
  z.resize(size);
  return base64(z);
}

/// A unit vector → int16 ×32767 per component; a non-finite vector → all −32768.
void quantise_unit(const Vec3& d, std::vector<std::int16_t>& out) {
  for (int a = 0; a < 3; ++a)
    out.push_back(d.allFinite() ? static_cast<std::int16_t>(std::lround(std::clamp(d[a], -1.0, 1.0) * 32767)) : std::int16_t(-32768));
}

/// One method's motion of a sequence → {offset, step, motion}: per frame the 66 joint values
/// quantised to 16 bits over the sequence's range (value = offset[axis] + (q + 32767)·step[axis]),
/// then the head ray's forward as int16 ×32767 (kMotionChannels a frame); see view_page.hpp.
json pack_motion(const eval::Motion& m, const std::vector<Vec3>& head) {
  double lo[3], hi[3], step[3];
  for (int a = 0; a < 3; ++a) lo[a] = std::numeric_limits<double>::infinity(), hi[a] = -lo[a];
  for (const BodyPose& p : m)
    for (const Vec3& v : p)
      for (int a = 0; a < 3; ++a) lo[a] = std::min(lo[a], v[a]), hi[a] = std::max(hi[a], v[a]);
  for (int a = 0; a < 3; ++a) step[a] = (hi[a] - lo[a]) / 65534.0;
  std::vector<std::int16_t> flat;
  flat.reserve(m.size() * kMotionChannels);
  for (std::size_t f = 0; f < m.size(); ++f) {
    for (const Vec3& v : m[f])
      for (int a = 0; a < 3; ++a) {
        const long q = step[a] > 0 ? std::lround((v[a] - lo[a]) / step[a]) - 32767 : -32767;
        flat.push_back(static_cast<std::int16_t>(std::clamp(q, -32767L, 32767L)));
      }
    quantise_unit(f < head.size() ? head[f] : Vec3::Constant(std::nan("")), flat);
  }
  return {{"offset", {lo[0], lo[1], lo[2]}}, {"step", {step[0], step[1], step[2]}},
          {"motion", pack_channels(flat, kMotionChannels)}};
}

void replace_once(std::string& s, const std::string& marker, const std::string& with) {
  const auto at = s.find(marker);
  if (at == std::string::npos) throw std::runtime_error("viewer page template: marker " + marker + " missing");
  s.replace(at, marker.size(), with);
}

/// --eval DIR/metrics.json: thresholds, θ₀ and the per-sequence rows; throws DataError naming
/// the file when it cannot be used.
struct EvalInput {
  json thresholds, theta0;
  std::map<std::pair<std::string, std::string>, json> rows;  // (method, id) → row
  std::size_t ambiguous = 0;
};

EvalInput read_eval(const std::string& dir) {
  if (!fs::exists(dir)) throw DataError(dir, "no such folder");
  if (!fs::is_directory(dir)) throw DataError(dir, "not a folder");
  const std::string path = (fs::path(dir) / "metrics.json").string();
  std::ifstream in(path);
  if (!in) throw DataError(path, "cannot read (not a `primereach evaluate --out` folder?)");
  json j;
  try {
    j = json::parse(in);
  } catch (const json::exception& e) {
    throw DataError(path, std::string("malformed JSON: ") + e.what());
  }
  if (!j.is_object() || !j.contains("per_sequence") || !j["per_sequence"].is_array())
    throw DataError(path, "no \"per_sequence\" list");
  EvalInput e;
  e.thresholds = j.value("thresholds", json::object());
  e.theta0 = j.value("theta0", json::object());
  std::size_t i = 0;
  for (const json& r : j["per_sequence"]) {
    if (!r.is_object() || !r.contains("method") || !r.contains("id") || !r["method"].is_string() || !r["id"].is_string())
      throw DataError(path, fmt::format("per_sequence[{}]: no method or id", i));
    ++i;
    // One method name under two conditions: the first row is kept (the page has no conditions).
    if (!e.rows.emplace(std::make_pair(r["method"].get<std::string>(), r["id"].get<std::string>()), r).second) ++e.ambiguous;
  }
  return e;
}

eval::MetricParams params_from(const json& t, const std::string& where) {
  try {
    return eval::thresholds_from_json(t);
  } catch (const json::exception& e) {
    throw DataError(where, std::string("bad \"thresholds\": ") + e.what());
  }
}

struct Method {
  std::string name, dir;  // dir empty: the ground truth
  bool usable = true;
  std::size_t shown = 0, missing = 0, bad = 0;
  std::string first_missing;
};

}  // namespace

std::string base64(const std::string& bytes) {
  static constexpr char kAlphabet[] = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  std::size_t i = 0;
  for (; i + 2 < bytes.size(); i += 3) {
    const unsigned v = (static_cast<unsigned char>(bytes[i]) << 16) | (static_cast<unsigned char>(bytes[i + 1]) << 8) |
                       static_cast<unsigned char>(bytes[i + 2]);
    out += {kAlphabet[v >> 18], kAlphabet[(v >> 12) & 63], kAlphabet[(v >> 6) & 63], kAlphabet[v & 63]};
  }
  if (i + 1 == bytes.size()) {
    const unsigned v = static_cast<unsigned char>(bytes[i]) << 16;
    out += {kAlphabet[v >> 18], kAlphabet[(v >> 12) & 63], '=', '='};
  } else if (i + 2 == bytes.size()) {
    const unsigned v = (static_cast<unsigned char>(bytes[i]) << 16) | (static_cast<unsigned char>(bytes[i + 1]) << 8);
    out += {kAlphabet[v >> 18], kAlphabet[(v >> 12) & 63], kAlphabet[(v >> 6) & 63], '='};
  }
  return out;
}

std::string page_html(const json& data, const std::string& title) {
  const std::string_view bundle = page_bundle();
  std::string lower(bundle);
  std::transform(lower.begin(), lower.end(), lower.begin(), [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  if (const auto at = lower.find("</script"); at != std::string::npos)
    throw std::runtime_error(fmt::format("viewer bundle: \"</script\" at byte {} would end the page's <script>", at));
  // '<' only occurs inside JSON strings, where \u003c means the same: no "</script" can appear.
  std::string payload;
  for (char c : data.dump(-1, ' ', false, json::error_handler_t::replace)) {
    if (c == '<') payload += "\\u003c";
    else payload += c;
  }
  std::string page(page_template());
  replace_once(page, kTitleMarker, escape_markup(title));
  replace_once(page, kDataMarker, "<script type=\"application/json\" id=\"pr-data\">" + payload + "</script>");
  replace_once(page, kScriptMarker, "<script>" + std::string(bundle) + "</script>");
  return page;
}

ViewResult write_view_page(const ViewOptions& o) {
  ViewResult result;
  const eval::DatasetIndex index = eval::read_index(o.dataset);

  std::vector<Method> methods(1);
  methods[0].name = eval::kGroundTruth;
  for (const ViewPred& p : o.preds) {
    Method m;
    m.name = p.method.empty() ? recording_name(fs::absolute(p.dir)) : p.method;
    m.dir = p.dir;
    for (const Method& other : methods)
      if (other.name == m.name)
        throw std::invalid_argument("two methods named \"" + m.name + "\" (the ground truth is \"" + eval::kGroundTruth +
                                    "\"); give --method");
    if (!fs::exists(p.dir)) {
      spdlog::error("view: --pred {}: no such folder (method {} left out)", p.dir, m.name);
      m.usable = false;
    } else if (!fs::is_directory(p.dir)) {
      spdlog::error("view: --pred {}: not a folder (method {} left out)", p.dir, m.name);
      m.usable = false;
    }
    methods.push_back(std::move(m));
  }

  // --eval: its thresholds and θ₀ and rows, or (named) nothing.
  std::optional<EvalInput> ev_in;
  if (!o.eval_dir.empty()) {
    try {
      ev_in = read_eval(o.eval_dir);
      if (ev_in->ambiguous)
        spdlog::warn("view: --eval {}: {} (method, id) rows appear under several conditions; the first is shown",
                     o.eval_dir, ev_in->ambiguous);
    } catch (const DataError& e) {
      spdlog::error("view: --eval {}: {}; metrics computed in-process instead", o.eval_dir, e.what());
      result.eval_failed = true;
    }
  }
  const std::string metrics_file = o.eval_dir.empty() ? "" : (fs::path(o.eval_dir) / "metrics.json").string();
  eval::MetricParams params;
  if (ev_in) {
    try {
      params = params_from(ev_in->thresholds, metrics_file);
    } catch (const DataError& e) {
      spdlog::error("view: --eval {}: {}; the default thresholds are used", o.eval_dir, e.what());
      result.eval_failed = true;
    }
  }

  // θ₀ as evaluate fits it (training split's gaze); --eval's values override per dataset.
  auto fitted = eval::fit_theta0(index, "train");
  std::map<std::string, eval::Theta0>& theta_per = fitted.first;
  const eval::Theta0 theta_fallback = fitted.second;
  if (ev_in)
    for (const auto& [d, t] : ev_in->theta0.items())
      if (t.is_object() && t.contains("rad") && t["rad"].is_number())
        theta_per[d] = eval::Theta0{t["rad"].get<double>(), "eval " + metrics_file, t.value("gaze_frames", std::size_t{0})};
  auto theta_of = [&](const std::string& d) {
    const auto it = theta_per.find(d);
    return it == theta_per.end() ? theta_fallback : it->second;
  };
  eval::Evaluation ev(params);
  ev.set_theta0(theta_per, theta_fallback);

  json sequences = json::array();
  std::size_t no_motion = 0;
  for (const eval::IndexEntry& e : index.sequences) {
    if (o.split != "all" && e.split != o.split) continue;
    if (e.n_frames == 0 || e.joints.empty()) {
      ++no_motion;
      continue;
    }
    eval::GroundTruth gt;
    try {
      gt = eval::read_ground_truth(index, e);
    } catch (const std::exception& ex) {
      spdlog::error("view: ground truth {}: {} (sequence left out)", e.id, ex.what());
      ++result.bad_ground_truth;
      continue;
    }
    json s = {{"id", e.id},         {"dataset", e.dataset},         {"recording", e.recording},
              {"action", e.action}, {"split", e.split},             {"text", e.text},
              {"frame", e.frame},   {"n_frames", e.n_frames},       {"prime_frame", e.prime_frame},
              {"gaze", nullptr}};
    s["target"] = {{"center", {e.target.x(), e.target.y(), e.target.z()}}};
    if (e.target_has_box) {
      s["target"]["min"] = {e.target_min.x(), e.target_min.y(), e.target_min.z()};
      s["target"]["max"] = {e.target_max.x(), e.target_max.y(), e.target_max.z()};
    }
    if (!e.gaze.empty()) {
      const std::string gaze_path = (fs::path(index.dir) / e.gaze).string();
      try {
        const NpyArray g = read_npy(gaze_path);
        if (g.shape.size() != 2 || g.shape[0] != gt.joints.size() || g.shape[1] != 3)
          throw DataError(gaze_path, fmt::format("gaze is not ({},3)", gt.joints.size()));
        std::vector<std::int16_t> q;
        q.reserve(3 * gt.joints.size());
        for (std::size_t f = 0; f < gt.joints.size(); ++f) quantise_unit(Vec3(g.data[3 * f], g.data[3 * f + 1], g.data[3 * f + 2]), q);
        s["gaze"] = pack_channels(q, 3);
      } catch (const std::exception& ex) {
        spdlog::warn("view: {}: {} (no gaze drawn)", e.id, ex.what());
      }
    }
    const double theta0 = theta_of(e.dataset).rad;
    json per_method = json::array();
    for (std::size_t mi = 0; mi < methods.size(); ++mi) {
      Method& m = methods[mi];
      if (!m.usable) continue;
      eval::Motion motion;
      if (m.dir.empty()) {
        motion = gt.joints;
        ev.add(m.name, "ground-truth", gt, motion);
      } else {
        const fs::path file = fs::path(m.dir) / (e.id + ".npy");
        if (!fs::exists(file)) {
          if (m.missing++ == 0) m.first_missing = file.string();
          continue;
        }
        try {
          motion = eval::read_motion(file.string(), e.n_frames);
        } catch (const std::exception& ex) {
          spdlog::error("view: --pred {} (method {}): {} (sequence {} shown without it)", m.dir, m.name, ex.what(), e.id);
          ++m.bad;
          ++result.bad_files;
          continue;
        }
        ev.add(m.name, kPredCondition, gt, motion);
      }
      ++m.shown;
      json entry = pack_motion(motion, eval::head_rays(motion, theta0).forward);
      entry["m"] = mi;  // remapped below once dropped methods are known
      entry["reach"] = eval::first_reach_frame(motion, e.target, params);
      per_method.push_back(std::move(entry));
    }
    s["methods"] = std::move(per_method);
    sequences.push_back(std::move(s));
  }
  if (sequences.empty())
    throw DataError(o.dataset + "/index.json",
                    fmt::format("no sequence with motion in the '{}' split ({} sequences, {} without motion, {} unreadable)",
                                o.split, index.sequences.size(), no_motion, result.bad_ground_truth));

  for (Method& m : methods) {
    if (!m.usable || m.dir.empty()) continue;
    if (m.missing)
      spdlog::warn("view: --pred {} (method {}): no prediction for {} of {} sequences, e.g. {}", m.dir, m.name, m.missing,
                   sequences.size(), m.first_missing);
    if (m.shown == 0) {
      spdlog::error("view: --pred {}: no usable prediction for any of the page's {} sequences ({} malformed, {} missing); "
                    "method {} left out",
                    m.dir, sequences.size(), m.bad, m.missing, m.name);
      m.usable = false;
    }
  }
  std::vector<int> new_index(methods.size(), -1);
  json methods_json = json::array();
  for (std::size_t mi = 0; mi < methods.size(); ++mi) {
    const Method& m = methods[mi];
    if (!m.usable) {
      result.dropped_methods.push_back(m.name);
      continue;
    }
    new_index[mi] = static_cast<int>(methods_json.size());
    methods_json.push_back({{"name", m.name},
                            {"pred", m.dir.empty() ? json(nullptr) : json(fs::absolute(m.dir).lexically_normal().string())},
                            {"sequences", m.shown}});
    result.methods.push_back(m.name);
  }

  // Metrics: --eval's row where it has (method, id), else this process's Evaluation.
  ev.finalize();
  std::map<std::pair<std::string, std::string>, json> computed;
  for (const json& r : ev.per_sequence_json())
    computed.emplace(std::make_pair(r["method"].get<std::string>(), r["id"].get<std::string>()), r);
  static const char* kMetricKeys[] = {"prime_success", "reach_success", "loc_err", "goal_mpjpe", "mpjpe", "foot_skating"};
  std::size_t from_eval = 0, from_here = 0;
  for (json& s : sequences) {
    const std::string id = s["id"];
    for (json& entry : s["methods"]) {
      const std::size_t mi = entry["m"];
      entry["m"] = new_index[mi];
      const std::pair<std::string, std::string> key{methods[mi].name, id};
      const json* row = nullptr;
      if (ev_in)
        if (auto it = ev_in->rows.find(key); it != ev_in->rows.end()) row = &it->second;
      entry["metrics_source"] = row ? "eval" : "computed";
      (row ? from_eval : from_here)++;
      if (!row) row = &computed.at(key);
      json metrics = json::object();
      for (const char* k : kMetricKeys) metrics[k] = row->value(k, json(nullptr));
      entry["metrics"] = std::move(metrics);
    }
  }
  if (ev_in && from_here)
    spdlog::info("view: {} (method, sequence) pairs not in {}: metrics computed in-process", from_here, metrics_file);

  json theta_json = json::object();
  for (const std::string& d : ev.datasets()) {
    const eval::Theta0 t = theta_of(d);
    theta_json[d] = {{"rad", t.rad}, {"deg", t.rad * 180 / M_PI}, {"source", t.source}, {"gaze_frames", t.frames}};
  }
  const std::string name = recording_name(fs::absolute(o.dataset));
  json data = {{"format", "primereach-view 2"},
               {"tool", "primereach 0.1.0"},
               {"dataset", name},
               {"path", fs::absolute(o.dataset).lexically_normal().string()},
               {"split", o.split},
               {"fps", params.fps},
               {"metrics_from", ev_in ? metrics_file : std::string("computed")},
               {"thresholds", ev.thresholds_json()},
               {"theta0", theta_json},
               {"methods", methods_json},
               {"sequences", std::move(sequences)}};
  const std::string page = page_html(data, name + " — primereach view");
  write_file_atomic(o.out, page);
  result.sequences = data["sequences"].size();
  result.page_bytes = page.size();
  if (no_motion) spdlog::info("view: {} sequence(s) without motion not shown", no_motion);
  return result;
}

}  // namespace pr::viewer
