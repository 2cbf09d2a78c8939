#include "server/session_request.h"

#include <cmath>
#include <utility>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "model/core/canonical_skeleton.h"
#include "model/core/foot_planting.h"
#include "model/core/status_macros.h"
#include "proto/convert/proto_convert.h"

namespace retarget {

namespace {

// ResourceExhausted naming `where` when `name` is longer than kMaxNameBytes.
absl::Status CheckNameLength(absl::string_view name, const std::string& where) {
  if (name.size() <= static_cast<size_t>(kMaxNameBytes)) return absl::OkStatus();
  return absl::ResourceExhaustedError(absl::StrCat(where, ": ", QuoteClientString(name),
                                                   " is longer than the limit of ",
                                                   kMaxNameBytes, " bytes"));
}

// A joint map's size and strings, before it is copied or looked into.
absl::Status CheckJointMap(const google::protobuf::Map<std::string, std::string>& map,
                           const std::string& where) {
  if (map.size() > static_cast<size_t>(kCanonicalJointCount)) {
    return absl::InvalidArgumentError(
        absl::StrCat(where, ": ", map.size(), " entries, more than the ", kCanonicalJointCount,
                     " canonical joints a map can name"));
  }
  for (const auto& entry : map) {
    RETURN_IF_ERROR(CheckNameLength(entry.first, where + " key"));
    RETURN_IF_ERROR(CheckNameLength(
        entry.second, absl::StrCat(where, "[", QuoteClientString(entry.first), "]")));
  }
  return absl::OkStatus();
}

// The sizes of everything the client named, before any of it is decoded.
absl::Status CheckSessionSizes(const v1::OpenSession& open, const std::string& field,
                               int max_joints) {
  for (const auto& [name, skeleton] :
       {std::pair{".source", &open.source()}, std::pair{".target", &open.target()}}) {
    if (skeleton->joints_size() > max_joints) {
      return absl::ResourceExhaustedError(absl::StrCat(field, name, ": ", skeleton->joints_size(),
                                                       " joints, more than the limit of ",
                                                       max_joints, " (--max-joints)"));
    }
    for (int j = 0; j < skeleton->joints_size(); ++j) {
      RETURN_IF_ERROR(CheckNameLength(skeleton->joints(j).name(),
                                      absl::StrCat(field, name, ".joints[", j, "].name")));
    }
  }
  RETURN_IF_ERROR(CheckNameLength(open.model(), field + ".model"));
  RETURN_IF_ERROR(CheckJointMap(open.source_joint_map(), field + ".source_joint_map"));
  return CheckJointMap(open.target_joint_map(), field + ".target_joint_map");
}

}  // namespace

std::string QuoteClientString(absl::string_view text) {
  if (text.size() <= static_cast<size_t>(kMaxQuotedBytes)) {
    return absl::StrCat("'", absl::CHexEscape(text), "'");
  }
  return absl::StrCat("'", absl::CHexEscape(text.substr(0, kMaxQuotedBytes)), "...' (",
                      text.size(), " bytes)");
}

absl::StatusOr<SessionRequest> DecodeSessionRequest(const v1::OpenSession& open,
                                                    const std::string& field, int max_joints) {
  RETURN_IF_ERROR(CheckSessionSizes(open, field, max_joints));
  SessionRequest request;
  request.fps = open.fps() == 0.0 ? 30.0 : open.fps();
  // At least 1: the answer deadline is periods of 1 / fps in integer
  // microseconds (a tiny fps overflowed it into a 1 us deadline).
  if (!std::isfinite(request.fps) || request.fps < 1.0 || request.fps > 1000.0) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ".fps: ", open.fps(), " is not in [1, 1000] frames per second"));
  }
  absl::StatusOr<Skeleton> source = SkeletonFromProto(open.source(), field + ".source");
  if (!source.ok()) return source.status();
  request.source = *std::move(source);
  if (open.target().joints_size() > 0) {
    absl::StatusOr<Skeleton> target = SkeletonFromProto(open.target(), field + ".target");
    if (!target.ok()) return target.status();
    request.target = *std::move(target);
  }
  switch (open.contacts()) {
    case v1::FOOT_CONTACTS_DEFAULT:
      request.plant_feet = kPlantFeetByDefault;
      break;
    case v1::FOOT_CONTACTS_ON:
      request.plant_feet = true;
      break;
    case v1::FOOT_CONTACTS_OFF:
      request.plant_feet = false;
      break;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat(field, ".contacts: unknown value ", static_cast<int>(open.contacts()),
                       " (FOOT_CONTACTS_DEFAULT, FOOT_CONTACTS_ON or FOOT_CONTACTS_OFF)"));
  }
  if (!v1::QueuePolicy_IsValid(open.queue_policy())) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ".queue_policy: unknown value ", static_cast<int>(open.queue_policy()),
        " (QUEUE_POLICY_DEFAULT, QUEUE_POLICY_SKIP_LATE or QUEUE_POLICY_ANSWER_ALL)"));
  }
  request.queue_policy = open.queue_policy();
  return request;
}

absl::StatusOr<JointMap> MapSessionSkeleton(
    const Skeleton& skeleton, const SkeletonSpec& spec,
    const google::protobuf::Map<std::string, std::string>& sent, const std::string& field,
    const std::string& map_field, const Motion* reference_pose) {
  absl::StatusOr<JointMap> map;
  if (!sent.empty()) {
    map = MapToCanonical(skeleton, UserJointMap(sent.begin(), sent.end()), reference_pose);
  } else if (spec.any || spec.joint_map.empty()) {
    map = MapToCanonical(skeleton, UserJointMap{}, reference_pose);
  } else {
    map = MapToCanonical(skeleton, spec.joint_map, reference_pose);
  }
  if (!map.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ": ",
        absl::StrReplaceAll(map.status().message(),
                            {{"--joint-map FILE.json, a JSON object", map_field + ", a map"},
                             {"the --joint-map file", map_field},
                             {"--joint-map file", map_field}})));
  }
  return map;
}

std::string ShapeMappingNote(const JointMap& map) {
  for (const CanonicalBinding& binding : map.bindings) {
    if (binding.rule == "shape") return map.notes.empty() ? "mapped by its shape" : map.notes.front();
  }
  return "";
}

int64_t ClipResponseBytesBound(const v1::SessionOpened& opened, int64_t frames,
                               int64_t target_joints) {
  // Per rotation: a Quat of four fixed32 floats (4 x 5 bytes) behind its tag
  // and length (2); per frame: the root Vec3 (3 x 5 + 2), three varints of at
  // most 11 bytes each, and the frame's own tag and length (at most 6).
  constexpr int64_t kPerJoint = 22;
  constexpr int64_t kPerFrame = 17 + 33 + 6;
  // The frame's length prefix grows by a byte per 7 bits of its size.
  const int64_t per_frame = kPerFrame + kPerJoint * target_joints + 5;
  return static_cast<int64_t>(opened.ByteSizeLong()) + 6 + frames * per_frame;
}

}  // namespace retarget
