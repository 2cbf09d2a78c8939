// Conversions between the core types (model/core) and the retarget.v1 wire
// messages, shared by the client and the server.
//
// What travels: a skeleton's joints (name, parent, rest TRS) and its uniform
// root_parent transform; per frame, the translation of joint 0 (the root) and
// one local rotation per joint. BVH channel layouts and End Sites do not
// travel (the receiver keeps its own copy of a file's skeleton when it needs
// them), nor do animated translations of non-root joints or animated scales:
// a frame read back gives every joint but joint 0 its rest translation and
// leaves Motion::scales empty.
#pragma once

#include <cstdint>
#include <string>
#include <string_view>

#include "absl/functional/function_ref.h"
#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "model/core/motion.h"
#include "model/core/skeleton.h"
#include "retarget/v1/retarget.pb.h"

namespace retarget {

// A field's name for an error message, made only when an error is: a frame's
// per-joint names ("frames[12].rotations[3] (joint 'Spine')") cost more to
// format than its values cost to check, and a valid frame needs none.
using FieldName = absl::FunctionRef<std::string()>;

// InvalidArgument when the skeleton cannot be expressed on the wire (a
// non-uniform root_parent scale) or fails Skeleton::Validate().
absl::StatusOr<v1::Skeleton> SkeletonToProto(const Skeleton& skeleton);

// Validates and converts. `field` names the message in errors ("source",
// "open.target"): every error is InvalidArgument and names the offending field,
// e.g. "source.joints[3].parent: 7 is not the index of an earlier joint".
// Checks: at least one joint; non-empty unique names; parent -1 or an earlier
// index; finite values; rotations of non-zero length (normalised on the way
// in; an unset rest_rotation/root_parent_rotation is the identity); rest_scale
// components positive when set (unset = 1, 1, 1); root_parent_scale >= 0
// (0 = unset = 1).
absl::StatusOr<Skeleton> SkeletonFromProto(const v1::Skeleton& proto,
                                           std::string_view field = "skeleton");

// Frame `frame` of `motion` (0 <= frame < motion.frame_count()).
// With `skeleton` (the motion's), joints other than the root whose translation
// leaves the rest travel too (Frame.joint_translations).
v1::Frame FrameToProto(const Motion& motion, int frame, int64_t index, int64_t capture_time_us,
                       const Skeleton* skeleton = nullptr);

// Appends one frame to `motion` (which must have motion->joint_count ==
// skeleton.size(); an empty Motion is set up for the skeleton). Errors are
// InvalidArgument naming `field` ("frames[12].rotations: 20 rotations for a
// skeleton of 22 joints"): wrong rotation count, non-finite values, zero-length
// rotations, and with unit_tolerance >= 0 rotations whose length differs from 1
// by more than it. Rotations are normalised.
absl::Status FrameFromProto(const v1::Frame& proto, const Skeleton& skeleton, Motion* motion,
                            std::string_view field = "frame", double unit_tolerance = -1.0);
// The same with the field's name made only for an error (a server's hot path).
absl::Status FrameFromProto(const v1::Frame& proto, const Skeleton& skeleton, Motion* motion,
                            FieldName field, double unit_tolerance = -1.0);
// The same for a server's answer (rotations are on the target skeleton).
absl::Status FrameFromProto(const v1::RetargetedFrame& proto, const Skeleton& skeleton,
                            Motion* motion, std::string_view field = "frame");

// The answer's counterpart of FrameToProto (for servers and test doubles).
v1::RetargetedFrame RetargetedFrameToProto(const Motion& motion, int frame, int64_t input_index,
                                           int64_t capture_time_us,
                                           const Skeleton* skeleton = nullptr);
// The same into `out`, which is cleared first; its allocated rotations are
// reused, so a stream answered into one message allocates nothing per frame.
void RetargetedFrameToProto(const Motion& motion, int frame, int64_t input_index,
                            int64_t capture_time_us, v1::RetargetedFrame* out,
                            const Skeleton* skeleton = nullptr);

}  // namespace retarget
