// A skeleton's reference ("retarget") pose and its file conventions, found
// rather than assumed.
//
// Every method compares a motion with a reference pose: copy gives a target
// joint the source joint's world rotation relative to it, the features see
// bodies in it. A file's all-zero-rotation pose is that pose only for rigs made
// like Mixamo's (a standing T-pose, Y up, facing +Z, centimetres). Capture
// files break each assumption: bones along their local X axis (the zero pose is
// a line or a folded figure), Z up, metres or inches, a ground-level root above
// the hips. FindReferencePose finds, for one skeleton:
//   - the reference pose: a standing T-pose (legs straight down, spine up, arms
//     out along the shoulder line, feet forward and flat) as local rotations of
//     the skeleton's own joints, found in this order:
//       1. a frame the caller names (--source-reference-frame), taken as it is
//          when it is a T-pose, else turned into one (step 4 on that frame);
//       2. the zero (rest) pose when it is a T-pose (Mixamo, most rigs; a glTF
//          bind pose): kept exactly, turned upright as a whole when it lies;
//       3. the first T-pose frame of the motion (a capture's calibration pose);
//       4. derived: the first standing frame (else the first frame, else the
//          zero pose) with each canonical chain turned to the canonical
//          directions by the smallest rotation (the hips and chest by their
//          up and left lines), so twists stay as the performer held them;
//          "doubtful" when no standing pose was found.
//   - the up axis (the world axis along the standing spine) and the forward
//     axis (the world axis nearest the facing), so the project's frame (Y up,
//     facing +Z, left +X) is one rotation of the file's;
//   - the unit, from the standing body's height (cm, m, mm or inches when the
//     height fits a person in one of them; otherwise scaled to a 170 cm body
//     and said so).
// ConformedSkeleton (conformed_skeleton.h) turns this into a skeleton in the
// project's conventions whose zero pose is the reference pose.
#pragma once

#include <string>
#include <vector>

#include <glm/gtc/quaternion.hpp>
#include <glm/vec3.hpp>

#include "absl/status/statusor.h"
#include "model/core/joint_map.h"
#include "model/core/motion.h"
#include "model/core/skeleton.h"

namespace retarget {

enum class ReferenceSource {
  kZeroPose,            // the file's zero (rest) pose, as it is
  kGivenFrame,          // the frame the caller named, as it is
  kTPoseFrame,          // the motion's first T-pose frame, as it is
  kDerivedFromGiven,    // the caller's frame turned into a T-pose
  kDerivedFromFrame,    // the first standing frame turned into a T-pose
  kDerivedFromZeroPose  // the zero pose turned into a T-pose
};

struct ReferencePose {
  // Local rotation of every joint in the reference pose (translations stay
  // the skeleton's rest translations).
  std::vector<glm::dquat> local_rotations;
  ReferenceSource source = ReferenceSource::kZeroPose;
  int frame = -1;  // the motion frame it came from, or -1 (the zero pose)
  // The file's world axes (unit, each one of +-X, +-Y, +-Z) along which the
  // standing body's spine points and towards which it faces.
  glm::dvec3 up{0.0, 1.0, 0.0};
  glm::dvec3 forward{0.0, 0.0, 1.0};
  // Centimetres per file unit (world units: glTF armature scales included).
  double centimetres_per_unit = 1.0;
  std::string unit = "cm";  // "cm", "m", "mm", "inch", or "none (...)"
  // The standing body's height in file units (crown estimated from the head).
  double body_height = 0.0;
  // The floor's height along `up` (file units): the lowest foot or toe of the
  // frame the reference came from, else of the motion's first standing frame,
  // else of the reference pose with the root at its rest. Copy places the
  // target's hips above its floor as the source's are above theirs.
  double floor = 0.0;
  int floor_frame = -1;  // the frame it came from, -1 = the reference pose
  // True when no standing pose was found: the result follows a pose that may
  // not be the performer's T-pose.
  bool doubtful = false;
  // One line: how it was found and what was assumed.
  std::string description;
  // True when every canonical bone points exactly along its canonical
  // direction (the derived sources, and StraightenedReference).
  bool straightened = false;

  // True when the project's conventions already hold: the zero pose is the
  // reference, Y up, facing +Z, centimetres (Mixamo): nothing to convert.
  bool IsIdentity() const;
};

struct ReferenceOptions {
  // A motion frame to take the reference pose from (-1: find one).
  int frame = -1;
  // Or a pose given apart from the motion: the first frame of `pose` (on the
  // same skeleton; a reference pose file), taken as a named frame is; the
  // motion still gives the floor and how the feet lie flat. Not with `frame`.
  const Motion* pose = nullptr;
};

// `motion` may be null (a skeleton alone: only the zero pose can be used) or
// hold any number of frames. InvalidArgument when the map does not fit the
// skeleton, the named frame does not exist, or the body has no height.
absl::StatusOr<ReferencePose> FindReferencePose(const Skeleton& skeleton, const JointMap& map,
                                                const Motion* motion,
                                                const ReferenceOptions& options = {});

// `reference` turned to the exact canonical directions as a derived one is
// (its bones by the smallest rotations, its feet facing forward with their
// pitch kept); up, facing and unit are kept, and a floor read from the pose
// itself is read again. `why` is appended to the description.
ReferencePose StraightenedReference(const Skeleton& skeleton, const JointMap& map,
                                    const ReferencePose& reference, const std::string& why);

// "zero pose", "frame 12", ... for messages.
std::string ReferenceSourceName(ReferenceSource source);

}  // namespace retarget
