#include "nodes/feature_encoder.hpp"

#include "nodes/pipeline.hpp"

namespace pr {

FeatureEncoder::FeatureEncoder(const Params& p) {
  options_.retarget = p.flag("retarget", false);
  options_.fix_facing_bug = p.flag("fix_facing_bug", false);
  p.check_all_used(type());
}

void FeatureEncoder::encode(Sequence& s) const {
  const std::size_t n = static_cast<std::size_t>(s.n_frames);
  if (n == 0 || s.canonical) return;
  if (s.joints.size() != n + 2) throw std::invalid_argument("feature_encoder: a sequence needs n_frames + 2 joint frames");
  // Features from frames s .. e+1 (T = N + 1 frames → N rows); their canonical transform maps
  // everything else. Retargeting, when asked for, re-poses all frames once first, so that
  // g(features) matches the stored joints.
  motion::Frames all(s.joints.begin(), s.joints.end());
  if (options_.retarget) all = motion::retarget_to_target_skeleton(all);
  motion::FeatureOptions once = options_;
  once.retarget = false;
  const motion::Frames frames(all.begin() + 1, all.end());
  motion::Canonical c;
  const motion::Features f = motion::joints_to_features(frames, once, &c);
  s.features.assign(f.data(), f.data() + f.size());
  s.joints = c.frames(all);
  const Target t = s.event.target;
  if (t.has_box) {
    Vec3 lo = Vec3::Constant(1e300), hi = Vec3::Constant(-1e300);
    for (int k = 0; k < 8; ++k) {
      const Vec3 corner((k & 1) ? t.max.x() : t.min.x(), (k & 2) ? t.max.y() : t.min.y(), (k & 4) ? t.max.z() : t.min.z());
      const Vec3 m = c.point(corner);
      lo = lo.cwiseMin(m);
      hi = hi.cwiseMax(m);
    }
    s.event.target = Target::box(lo, hi);
    s.event.target.center = c.point(t.center);
  } else {
    s.event.target = Target::point(c.point(t.center));
  }
  // Conditions: start pose, initial velocity, goal pose, object location.
  s.conditions.assign(201, 0.0);
  const BodyPose& x0 = s.joints[0];
  const BodyPose& x1 = s.joints[1];
  const BodyPose& xn = s.joints[n];
  for (int j = 0; j < kBodyJoints; ++j)
    for (int k = 0; k < 3; ++k) {
      s.conditions[3 * j + k] = x1[j][k];
      s.conditions[66 + 3 * j + k] = x1[j][k] - x0[j][k];
      s.conditions[132 + 3 * j + k] = xn[j][k];
    }
  for (int k = 0; k < 3; ++k) s.conditions[198 + k] = s.event.target.center[k];
  for (std::size_t i = 0; i + 2 < s.gaze.size(); i += 3) {
    const Vec3 d = c.direction(Vec3(s.gaze[i], s.gaze[i + 1], s.gaze[i + 2]));
    for (int k = 0; k < 3; ++k) s.gaze[i + k] = d[k];
  }
  s.canonical = true;
  s.canonical_transform = {c.floor, c.ox, c.oz, c.q0.w, c.q0.x, c.q0.y, c.q0.z};
}

void FeatureEncoder::process(const Envelope& in, Emitter& out) {
  if (in.type() == MsgType::kSequence) {
    const Sequence& s = *in.get<Sequence>();
    if (s.n_frames == 0 || s.canonical) {
      out.emit(in);
      return;
    }
    Sequence encoded = s;
    encode(encoded);
    ++encoded_[in.header.stream];
    out.emit(in.header.stream, in.header.t_capture, std::move(encoded));
    return;
  }
  if (in.type() == MsgType::kEndOfStream) {
    forward_end_of_stream(in, out, type(), {{"encoded", encoded_[in.header.stream]}});
    encoded_.erase(in.header.stream);
    return;
  }
  out.emit(in);
}

}  // namespace pr
