// Converting between the wire format (retarget.v1) and model/core types, with
// validation whose messages name the offending field
// ("frames[3].rotations[5]: not a unit quaternion (|q| = 1.7)").
#pragma once

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "model/core/motion.h"
#include "model/core/skeleton.h"
#include "retarget/v1/retarget.pb.h"

namespace retarget {

// How far |q| may be from 1 before a rotation is rejected; accepted ones are
// normalised.
inline constexpr double kUnitQuaternionTolerance = 1e-3;

// InvalidArgument naming `field` (e.g. "open.source") for an empty skeleton,
// bad parents, non-finite values or a bad rest rotation.
absl::StatusOr<Skeleton> SkeletonFromProto(const v1::Skeleton& proto, const std::string& field);
v1::Skeleton SkeletonToProto(const Skeleton& skeleton);

// Writes frame `frame` of `motion` (whose rows must already hold the rest
// translations of `skeleton`) from `proto`: the root translation on joint 0,
// one rotation per joint. InvalidArgument naming `field` (e.g. "frames[3]" or
// "frame") for a wrong rotation count, NaN/Inf or a non-unit quaternion.
absl::Status FrameFromProto(const v1::Frame& proto, const Skeleton& skeleton,
                            const std::string& field, Motion* motion, int frame);

// Frame `frame` of `motion` (on the target skeleton) as a RetargetedFrame.
void FrameToProto(const Motion& motion, int frame, v1::RetargetedFrame* out);

}  // namespace retarget
