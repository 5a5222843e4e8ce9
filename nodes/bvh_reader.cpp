#include "nodes/bvh_reader.hpp"

#include <fmt/format.h>
#include <spdlog/spdlog.h>

#include <algorithm>
#include <cctype>
#include <filesystem>
#include <limits>
#include <memory>
#include <mutex>

#include "nodes/readers/batch_source.hpp"
#include "nodes/readers/bvh.hpp"
#include "nodes/readers/stream_merger.hpp"

namespace pr {
namespace {

namespace fs = std::filesystem;
constexpr const char* kNode = "bvh_reader";

// One file's motion, decoded on first use and shared by its three sources (which the graph may
// drive from different threads; after decoding it is read-only).
class BvhFile {
 public:
  BvhFile(bvh::Header h, bvh::JointMap m, double scale) : header_(std::move(h)), map_(m), scale_(scale) {}

  const bvh::Motion& motion() {
    std::call_once(once_, [this] {
      motion_ = bvh::read_motion(header_, map_, scale_);
      spdlog::debug("{}: {} frames, head calibrated on {} of {} upright frames", header_.path,
                    motion_.frames.size(), motion_.calib.upright_frames, motion_.calib.frames);
    });
    return motion_;
  }

 private:
  bvh::Header header_;
  bvh::JointMap map_;
  double scale_;
  std::once_flag once_;
  bvh::Motion motion_;
};

// Turns the decoded frames into batches of one payload type; the body source also carries the
// in-band error reports, each in its place in the frame sequence.
template <class Batch>
class FrameSource : public Source {
 public:
  using Sample = typename BatchQueue<Batch>::Sample;
  using Make = Sample (*)(const bvh::Frame&);

  FrameSource(std::string name, std::shared_ptr<BvhFile> file, Make make, bool with_problems)
      : name_(std::move(name)),
        file_(std::move(file)),
        make_(make),
        with_problems_(with_problems),
        queue_({}) {}

  std::string name() const override { return name_; }

  bool next(Envelope& out) override {
    while (!queue_.pop(out)) {
      if (done_) return false;
      fill();
    }
    return true;
  }

 private:
  void fill() {
    const bvh::Motion& m = file_->motion();
    while (i_ < m.frames.size() && !queue_.has_ready()) {
      push_problems(m, i_);
      queue_.add(make_(m.frames[i_++]));
    }
    if (i_ == m.frames.size() && !queue_.has_ready()) {
      push_problems(m, std::numeric_limits<std::size_t>::max());
      queue_.flush();
      done_ = true;
    }
  }
  void push_problems(const bvh::Motion& m, std::size_t before) {
    if (!with_problems_) return;
    for (; p_ < m.problems.size() && m.problems[p_].before_frame <= before; ++p_) {
      const auto& prob = m.problems[p_];
      spdlog::warn("{}", prob.message);
      queue_.push(error_envelope(kNode, prob.where, prob.message, prob.t, prob.fatal));
    }
  }

  std::string name_;
  std::shared_ptr<BvhFile> file_;
  Make make_;
  bool with_problems_;
  BatchQueue<Batch> queue_;
  std::size_t i_ = 0, p_ = 0;
  bool done_ = false;
};

BodySample make_body(const bvh::Frame& f) { return {f.t, f.joints}; }
PoseSample make_pose(const bvh::Frame& f) { return {f.t, f.camera}; }
GazeSample make_gaze(const bvh::Frame& f) {
  return {f.t, Vec3::UnitZ(), std::numeric_limits<double>::quiet_NaN()};
}

bool is_bvh(const fs::path& p) {
  std::string ext = p.extension().string();
  for (auto& c : ext) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return ext == ".bvh";
}

std::vector<std::string> expand_paths(const std::vector<std::string>& items) {
  std::vector<std::string> out;
  for (const auto& item : items) {
    std::error_code ec;
    if (fs::is_directory(item, ec)) {
      std::vector<std::string> found;
      for (const auto& e : fs::directory_iterator(item, ec))
        if (e.is_regular_file() && is_bvh(e.path())) found.push_back(e.path().string());
      if (ec)
        throw ConfigError(fmt::format("{}: path={}: cannot list folder: {}", kNode, item, ec.message()));
      if (found.empty()) throw ConfigError(fmt::format("{}: path={}: no .bvh files in folder", kNode, item));
      std::sort(found.begin(), found.end());
      out.insert(out.end(), found.begin(), found.end());
    } else if (fs::is_regular_file(item, ec)) {
      out.push_back(item);
    } else {
      throw ConfigError(fmt::format("{}: path={}: no such file or folder", kNode, item));
    }
  }
  return out;
}

Recording open_one(const std::string& path, double scale_param) {
  bvh::Header h = bvh::read_header(path);  // DataError path:line on bad syntax
  if (h.skeleton.joints.empty()) throw DataError(path + ":1", "no joints in HIERARCHY");
  bvh::JointMap map = bvh::map_joints(h.skeleton, path);
  double scale = scale_param > 0 ? scale_param : bvh::default_scale(map.kind);
  if (scale <= 0)
    throw ConfigError(
        fmt::format("{}: skeleton is neither Bandai-Namco dataset-1 nor CMU, so its unit is "
                    "unknown: give scale= (metres per BVH unit, e.g. scale=0.01 for cm)",
                    path));
  double fps = 1.0 / h.frame_time;

  Recording rec;
  StreamInfo& info = rec.info;
  info.dataset = bvh::dataset_name(map.kind);
  info.recording = fs::path(path).stem().string();
  info.source = path;
  info.world_up = 'y';
  info.has_pose = info.has_gaze = info.has_body = true;
  info.device_T_gaze = Pose{};  // the device is the head camera
  info.notes = fmt::format(
      "skeleton {} ({} joints); scale {} m/unit ({}); {:.3f} fps (Frame Time {}); {} frames declared. "
      "No eye tracker: device = head camera at the Head joint (X left, Y up, Z forward), its forward and up "
      "calibrated per file as the mean head-local body forward/up over upright frames "
      "(pelvis-to-neck within 30 deg of +Y); gaze proxy = head forward (eye-in-head yaw = pitch = 0, "
      "no downward eye bias), depth unknown.",
      info.dataset, h.skeleton.joints.size(), scale, scale_param > 0 ? "given" : "detected", fps,
      h.frame_time, h.frames);

  auto file = std::make_shared<BvhFile>(std::move(h), map, scale);
  // Body first: it carries the error reports, which then precede same-time samples of the others.
  rec.sources.push_back(std::make_unique<FrameSource<BodyBatch>>("bvh_body", file, &make_body, true));
  rec.sources.push_back(std::make_unique<FrameSource<PoseBatch>>("bvh_head_pose", file, &make_pose, false));
  rec.sources.push_back(
      std::make_unique<FrameSource<GazeSampleBatch>>("bvh_gaze_proxy", file, &make_gaze, false));
  return rec;
}

}  // namespace

std::vector<Recording> open_bvh(const Params& p) {
  auto items = p.list("path");
  if (items.empty()) throw ConfigError(fmt::format("{}: missing required parameter 'path'", kNode));
  double scale = p.real("scale", 0.0);
  if (p.has("scale") && scale <= 0)
    throw ConfigError(fmt::format("{}: scale={} must be positive", kNode, scale));
  p.check_all_used(kNode);

  std::vector<Recording> out;
  for (const auto& path : expand_paths(items)) out.push_back(open_one(path, scale));
  return out;
}

std::vector<BodyPose> read_bvh_frames(const std::string& path, double fps, const std::string& scale, double* native_fps,
                                      std::string* dataset) {
  Params p;
  p.set("path", path);
  if (!scale.empty()) p.set("scale", scale);
  auto recs = open_bvh(p);
  if (recs.empty()) throw DataError(path, "not a BVH file");
  std::vector<BodySample> body;
  read_recording_sequentially(1, recs[0], [&](const Envelope& e) {
    if (const auto* b = e.get<BodyBatch>()) body.insert(body.end(), b->samples.begin(), b->samples.end());
    if (const auto* r = e.get<ErrorReport>()) spdlog::warn("{}: {}", r->where, r->message);
  });
  if (body.size() < 2) throw DataError(path, "fewer than 2 frames");
  if (native_fps) *native_fps = (body.size() - 1) / ns_to_s(body.back().t - body.front().t);
  if (dataset) *dataset = recs[0].info.dataset;
  std::vector<BodyPose> out;
  std::size_t i = 1;
  for (std::int64_t k = 0;; ++k) {
    const TimeNs t = body.front().t + static_cast<TimeNs>(std::llround(k * 1e9 / fps));
    if (t > body.back().t) break;
    while (body[i].t < t) ++i;
    const double w = static_cast<double>(t - body[i - 1].t) / static_cast<double>(body[i].t - body[i - 1].t);
    BodyPose p2;
    for (int j = 0; j < 22; ++j) p2[j] = body[i - 1].joints[j] + w * (body[i].joints[j] - body[i - 1].joints[j]);
    out.push_back(p2);
  }
  return out;
}

}  // namespace pr
