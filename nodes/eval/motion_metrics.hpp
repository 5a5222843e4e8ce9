#pragma once
// The paper's six evaluation metrics on one sequence (metrics.md §1-5), as plain functions.
//
// Joints are [N][22] in the sequence's canonical frame (Y-up, metres, 20 fps); `target` is the
// object location o in the same frame. Nothing here reads files or knows about datasets: the
// evaluation (evaluation.hpp) and the metrics node put these together.
#include <optional>
#include <vector>

#include "messages/geometry.hpp"

namespace pr::eval {

using Motion = std::vector<BodyPose>;

/// Thresholds, with the paper's defaults.
struct MetricParams {
  double fps = 20;
  double prime_delta_m = 0.25;    // δ: point-to-ray distance for "primed"
  double prime_tau_s = 0.1;       // τ: the dwell (2 frames → 3 frames inclusive)
  double prime_sigma_s = 1.0;     // σ: window around the ground-truth prime frame
  double decel_epsilon = 1e-6;    // Δω < −ε (rad/s) so float noise on a still head never counts
  bool require_onset = false;     // also demand dist_{t−1} > δ (off: the formula taken literally)
  double reach_m = 0.10;          // either wrist within this of o at any frame
  double loc_err_m = 0.5;         // final pelvis xz error ≥ this is a failure
  double contact_height_m = 0.05; // foot skating: contact below this height
  double skate_speed_mps = 0.5;   // foot skating: faster than this while in contact
  int tau_frames() const;
  int sigma_frames() const;
};

/// The head ray of each frame (§1.1): origin h_t = X_t[15], calibrated forward f_t.
struct HeadRays {
  std::vector<Vec3> origin, forward;
};

/// f⁰_t = normalize(l_t × u_t) rotated about l_t by theta0 (radians; θ₀ < 0 pitches up).
HeadRays head_rays(const Motion& joints, double theta0);
/// The neck→head up u_t and right→left shoulder l_t of one frame (normalised).
Vec3 head_up(const BodyPose& p);
Vec3 head_left(const BodyPose& p);

/// Signed angle about l_t from f⁰_t to `gaze` (the gaze projected on the plane ⊥ l_t), radians;
/// nullopt when the gaze is NaN or (nearly) parallel to l_t. θ₀ is the median of these.
std::optional<double> gaze_pitch_offset(const BodyPose& p, const Vec3& gaze);

/// Point-to-ray distance (§1.2): perpendicular distance in front of the origin, else to the origin.
double point_ray_distance(const Vec3& origin, const Vec3& forward, const Vec3& o);

/// Per-frame quantities behind Prime Success, so that thresholds can be swept cheaply.
struct PrimeTrace {
  std::vector<double> dist;   // dist_t
  std::vector<double> omega;  // ω_t, rad/s (ω_0 = NaN)
};
PrimeTrace prime_trace(const HeadRays& rays, const Vec3& o, double fps);

/// §1.3: ∃ t ∈ [t_p − σ, t_p + σ] ∩ [2, N−1−τ] with dist_k ≤ δ for k = t..t+τ and Δω_t < −ε.
bool prime_success(const PrimeTrace& trace, int prime_frame, const MetricParams& p);
/// §2: min over frames and both wrists (20, 21) of the distance to o is ≤ reach_m.
bool reach_success(const Motion& pred, const Vec3& o, const MetricParams& p);
/// The first frame at which either wrist is within reach_m of o (the "reach moment"); −1 if none.
int first_reach_frame(const Motion& pred, const Vec3& o, const MetricParams& p);
/// §3: the final pelvis is ≥ loc_err_m from the ground truth's in the ground plane.
bool location_error(const Motion& pred, const Motion& gt, const MetricParams& p);
/// §4: mean joint error of the last frame, and over all frames (metres; no alignment).
double goal_mpjpe(const Motion& pred, const Motion& gt);
double mpjpe(const Motion& pred, const Motion& gt);
/// §5 (GMD's calculate_skating_ratio, valid frames only): fraction of the N−1 transitions where a
/// foot in contact slides. nullopt when the feet never move (a static motion: the paper's "--").
std::optional<double> foot_skating(const Motion& pred, const MetricParams& p);

/// Ours, not the paper's: the largest displacement of any joint between two consecutive frames
/// (metres; 0 for fewer than 2 frames). A single-frame pose flip shows as a jump far above the
/// ground truth's.
double largest_joint_jump(const Motion& m);
/// Ours: frames t (1 ≤ t ≤ N−2) where some joint is out of place for that frame alone — more than
/// jump_m from both neighbours, which are within half the smaller of those two of each other (a
/// pose that flips and flips back). The ground truth has none; a count, not a fraction.
int single_frame_flips(const Motion& m, double jump_m = 0.25);

/// All six on one sequence, and the largest joint jump.
struct SequenceMetrics {
  bool prime_success = false, reach_success = false, loc_err = false;
  double goal_mpjpe = 0, mpjpe = 0;
  std::optional<double> foot_skating;
  double max_joint_jump = 0;  // largest_joint_jump (ours)
  int flip_frames = 0;        // single_frame_flips (ours)
};
SequenceMetrics evaluate_sequence(const Motion& pred, const Motion& gt, const Vec3& o, int prime_frame,
                                  double theta0, const MetricParams& p);

}  // namespace pr::eval
