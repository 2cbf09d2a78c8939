// Scoring a retargeted clip against the ground truth, exactly as method.md
// "How results are scored" describes, so numbers compare across runs.
//
// Definitions (where method.md leaves room, the choice made here):
// - Positions are the canonical joints' world translations; the up axis is +Y
//   (BVH and glTF after root_parent are Y-up). "Horizontal" means the XZ plane.
// - Windows: [0,120), [120,240), ... and, if frames remain, one last window
//   [n-120, n) that overlaps the previous one; a clip of n <= 120 frames is the
//   single window [0, n). Every window is scored on its own.
// - Alignment: in each window the whole prediction is translated by
//   truth_root(s) - pred_root(s), s the window's first frame (no rotation).
// - global MSE: mean over the window's frames and the 22 joints of the squared
//   distance between aligned prediction and truth.
// - local MSE: per frame and clip, p_j - p_root rotated by the inverse of that
//   clip's heading rotation (a rotation about +Y), then as global MSE.
//   Heading at frame f: the direction of (R_world(f) * R_rest^-1) * (+Z)
//   projected on the XZ plane, where R_world is the root's world rotation and
//   R_rest its rest world rotation. With identity rest rotations (BVH) this is
//   the root joint's local +Z axis projected on the ground, as method.md says;
//   for rigs whose rest rotations are not identity (glTF) it is where the rest
//   pose's +Z (the facing direction) has turned to. If the projection is shorter
//   than 1e-6 (root's +Z pointing straight up or down), the previous frame's
//   heading of the window is kept (identity on a window's first frame).
// - h: the truth's rest canonical skeleton's sum of bone lengths
//   Hips-Spine-Spine1-Spine2-Neck-Head and LeftUpLeg-LeftLeg-LeftFoot-LeftToeBase
//   (8 bones: Spine..Head and LeftLeg..LeftToeBase to their parents).
// - normalised error: global MSE / h^2 * 1000.
// - foot skate, for the joints LeftFoot, LeftToeBase, RightFoot, RightToeBase:
//   the velocity at frame t is p_t - p_{t-1}, defined for frames t of the window
//   other than its first (both frames inside the window, so windows stay
//   independent). Floor = the lowest Y of the 4 joints over the whole truth
//   clip (all frames, not just the window). Truth joint j is in contact at t
//   when y_t - floor < 0.05 h and |p_t - p_{t-1}| (3-D distance) < 0.005 h.
//   The window's skate = mean over its contact (frame, joint) pairs of the
//   prediction's horizontal speed |(p_t - p_{t-1}).xz| in units per frame.
//   A window without contact pairs has no skate value: it is left out of the
//   skate mean and counted in ScoreSummary::windows_without_contact.
// - contact slide (same contacts): per run of consecutive contact frames of one
//   joint inside the window (a run of 2+ frames), the prediction's horizontal
//   distance between the run's first and last frame; the window's slide = the
//   mean over its runs (none without runs, like skate). Skate is the speed;
//   slide is how far a planted foot ends up from where it touched down.
// - foot penetration: mean over the window's frames and the 4 joints of
//   max(0, floor - y) of the prediction (unaligned: the floor is the truth's
//   world floor, and both clips stand in the same world), in file units.
// - Aggregation: mean +- standard error over all windows of all clips,
//   SE = sample standard deviation (n - 1) / sqrt(n); SE is 0 for n < 2.
#pragma once

#include <array>
#include <optional>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "model/core/animation.h"
#include "model/core/canonical_skeleton.h"
#include "model/core/transform.h"

namespace retarget {

inline constexpr int kScoreWindowFrames = 120;

// The canonical joints whose skate is measured.
inline constexpr std::array<int, 4> kSkateJoints = {kLeftFoot, kLeftToeBase, kRightFoot,
                                                    kRightToeBase};

// One clip in canonical form: what CanonicalWorldTransforms and
// CanonicalRestTransforms (joint_map.h) return.
struct CanonicalClip {
  // Frame-major: frame f, canonical joint c at f * 22 + c.
  std::vector<Transform> world;
  // The rest pose's canonical world transforms (heading reference; the truth's
  // also gives the height h).
  std::array<Transform, kCanonicalJointCount> rest;

  int frame_count() const { return static_cast<int>(world.size()) / kCanonicalJointCount; }
};

// Scores of one window [begin, end) of one clip.
struct WindowScores {
  int begin = 0;
  int end = 0;
  double global_mse = 0.0;
  double local_mse = 0.0;
  double norm = 0.0;  // global_mse / h^2 * 1000
  // Mean horizontal speed of the prediction's feet/toes over the truth's
  // contact frames; empty when the window has no contact frame.
  std::optional<double> skate;
  int contact_count = 0;  // contact (frame, joint) pairs behind `skate`
  std::optional<double> slide;  // mean horizontal drift over contact runs
  double penetration = 0.0;     // mean depth of the feet below the truth's floor
  std::array<double, kCanonicalJointCount> per_joint_global{};
  std::array<double, kCanonicalJointCount> per_joint_local{};
};

struct ClipScores {
  double height = 0.0;        // h of the truth
  double floor_height = 0.0;  // lowest truth foot/toe Y over the clip
  std::vector<WindowScores> windows;
};

struct MeanSe {
  double mean = 0.0;
  double se = 0.0;  // sample std / sqrt(count); 0 when count < 2
  int count = 0;
};

struct ScoreSummary {
  MeanSe global_mse;
  MeanSe local_mse;
  MeanSe norm;
  MeanSe skate;  // over the windows that have contact frames (skate.count)
  MeanSe slide;  // over the windows that have contact runs
  MeanSe penetration;
  int windows = 0;
  int windows_without_contact = 0;
  std::array<MeanSe, kCanonicalJointCount> per_joint_global;
  std::array<MeanSe, kCanonicalJointCount> per_joint_local;
};

// Mean and standard error of `values`.
MeanSe ComputeMeanSe(const std::vector<double>& values);

// The scoring windows of a clip of `frame_count` frames (none for 0).
std::vector<std::pair<int, int>> ScoreWindows(int frame_count);

// h from rest canonical transforms (see above).
double CanonicalHeight(const std::array<Transform, kCanonicalJointCount>& rest);

// Unit heading (XZ, y = 0) of the root at `frame`, or nullopt when degenerate.
std::optional<glm::dvec3> RootHeading(const CanonicalClip& clip, int frame);

// Scores `pred` against `truth`. InvalidArgument when the frame counts differ,
// a clip is empty or not a whole number of 22-joint frames, or h is not
// positive.
absl::StatusOr<ClipScores> ScoreClip(const CanonicalClip& pred, const CanonicalClip& truth);

// The same scores with lengths multiplied by `factor` (a unit change, e.g.
// 100 for metres to centimetres): MSEs x factor^2, skate, slide and
// penetration x factor; the normalised error is unit-free and stays.
void ScaleLengths(double factor, WindowScores* scores);

// Mean +- SE over every window given.
ScoreSummary Summarize(const std::vector<WindowScores>& windows);
ScoreSummary Summarize(const std::vector<ClipScores>& clips);

// File-level helper (metrics_files.cc): maps both skeletons with
// MapToCanonical, computes their canonical transforms and scores them.
// Errors of the mapping are passed on with the animation's source prefixed.
absl::StatusOr<std::vector<WindowScores>> ScoreAnimations(const Animation& pred,
                                                          const Animation& truth);

}  // namespace retarget
