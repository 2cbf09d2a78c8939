// What an OpenSession asks for, decoded and checked before any model is looked
// up: the size limits, fps, skeletons, joint maps and foot-contact choice. No
// LibTorch here, so the wire's validation is fuzzed on its own
// (fuzz/session_request_fuzzer.cc) exactly as the server runs it.
#pragma once

#include <cstdint>
#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "model/checkpoint/manifest.h"
#include "model/core/joint_map.h"
#include "model/core/skeleton.h"
#include "retarget/v1/retarget.pb.h"

namespace retarget {

// --max-joints' default: a few hundred joints per skeleton (a game rig with
// fingers and face has ~200; per-frame work is O(joints) on the shared thread).
inline constexpr int kDefaultMaxJoints = 512;

// The longest joint name, joint-map key or value and model name a client may
// send, in bytes (a game rig's longest joint name is a few dozen): each is
// copied into every skeleton an open stream keeps.
inline constexpr int kMaxNameBytes = 256;
// The most of a client's string a status quotes: a status travels as
// metadata, which gRPC limits (8 KB), and must stay small whatever was sent.
inline constexpr int kMaxQuotedBytes = 64;

// `text` as a status quotes it: C-escaped, cut to kMaxQuotedBytes with the
// full length said ("'mixamorig:Hi...' (15000 bytes)").
std::string QuoteClientString(absl::string_view text);

// How far |q| of an incoming rotation may be from 1 before it is refused;
// accepted rotations are normalised.
inline constexpr double kUnitQuaternionTolerance = 1e-3;

struct SessionRequest {
  double fps = 30.0;  // OpenSession.fps, 30 when unset
  Skeleton source;
  Skeleton target;  // empty when the caller sent none (the model's own target)
  bool plant_feet = false;  // OpenSession.contacts resolved (DEFAULT: kPlantFeetByDefault)
  v1::QueuePolicy queue_policy = v1::QUEUE_POLICY_DEFAULT;  // a value this server knows

  // A decoded skeleton has at least one joint (SkeletonFromProto).
  bool has_target() const { return target.size() > 0; }
};

// ResourceExhausted naming the limit for a skeleton of more than `max_joints`
// joints, a joint name, joint-map key or value or model name of more than
// kMaxNameBytes, and InvalidArgument for a joint map of more entries than
// the canonical joints it can name (all checked before anything is decoded or
// copied); InvalidArgument naming the field
// (prefixed by `field`, "open" or "session") for a bad fps, skeleton,
// contacts or queue_policy value.
absl::StatusOr<SessionRequest> DecodeSessionRequest(const v1::OpenSession& open,
                                                    const std::string& field, int max_joints);

// The joint map of one side of a session: `sent` (the caller's map from
// OpenSession) wins when given; else the model's own map for a fixed skeleton
// (`spec`); else automatic, names no rule knows read from the skeleton's shape
// in its rest pose or in `reference_pose` (the side's OpenSession reference
// pose as a one-frame motion; may be null). Errors are InvalidArgument
// prefixed by `field` and name the message field a gRPC caller can send
// (`map_field`), not the CLI's flag.
absl::StatusOr<JointMap> MapSessionSkeleton(
    const Skeleton& skeleton, const SkeletonSpec& spec,
    const google::protobuf::Map<std::string, std::string>& sent, const std::string& field,
    const std::string& map_field, const Motion* reference_pose = nullptr);

// The mapping's note for SessionOpened when a skeleton was mapped by its
// shape (humanoid_topology.h), else "".
std::string ShapeMappingNote(const JointMap& map);

// An upper bound of the serialized size of a RetargetClipResponse holding
// `opened` and `frames` frames of `target_joints` rotations: what a clip's
// answer can reach, known before any work.
int64_t ClipResponseBytesBound(const v1::SessionOpened& opened, int64_t frames,
                               int64_t target_joints);

}  // namespace retarget
