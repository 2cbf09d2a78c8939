#include "server/session.h"

#include <optional>
#include <tuple>
#include <utility>

#include "absl/strings/str_cat.h"
#include "model/nn/retarget_model.h"
#include "model/nn/stream_retargeter.h"
#include "proto/convert/proto_convert.h"
#include "server/model_repository.h"
#include "server/session_request.h"

namespace retarget {
namespace {

bool SameJointNames(const Skeleton& a, const Skeleton& b) {
  if (a.size() != b.size()) return false;
  for (int j = 0; j < a.size(); ++j) {
    if (a.joints[j].name != b.joints[j].name || a.joints[j].parent != b.joints[j].parent) {
      return false;
    }
  }
  return true;
}

bool SourceFits(const SkeletonSpec& spec, const Skeleton& source) {
  return spec.any || SameJointNames(spec.skeleton, source);
}

}  // namespace

Session::Session() = default;
Session::~Session() = default;
Session::Session(Session&&) noexcept = default;
Session& Session::operator=(Session&&) noexcept = default;

absl::StatusOr<Session> OpenRetargetSession(const ModelRepository& repository,
                                            const v1::OpenSession& open, const std::string& field,
                                            int max_joints) {
  absl::StatusOr<SessionRequest> request = DecodeSessionRequest(open, field, max_joints);
  if (!request.ok()) return request.status();
  // Whether the caller sent a target: read before the move (the model's own may fill in).
  const bool has_target = request->has_target();
  Session session;
  session.fps = request->fps;
  session.queue_policy = request->queue_policy;
  session.source = std::move(request->source);
  session.target = std::move(request->target);

  if (!open.model().empty()) {
    absl::StatusOr<std::shared_ptr<const RetargetModel>> model =
        repository.Get(open.model(), open.version(), field);
    if (!model.ok()) return model.status();
    session.model = *model;
    session.model_name = open.model();
  } else {
    // Router: the exact (source, target) pair first, else a model conditioned
    // on the target skeleton.
    const auto ready = repository.NewestReady();
    for (int pass = 0; pass < 2 && session.model == nullptr; ++pass) {
      for (const auto& [name, model] : ready) {
        const Manifest& m = model->manifest();
        if (!SourceFits(m.source, session.source)) continue;
        const bool match =
            pass == 0 ? !m.target.any &&
                            (!has_target || SameJointNames(m.target.skeleton, session.target))
                      : m.target.any && has_target;
        if (match) {
          session.model = model;
          session.model_name = name;
          break;
        }
      }
    }
    if (session.model == nullptr) {
      return absl::NotFoundError(absl::StrCat(
          field, ".model: empty and no ready model fits this source",
          has_target ? " and target skeleton" : " skeleton (a conditioned model needs a target)"));
    }
  }
  const Manifest& manifest = session.model->manifest();
  if (!SourceFits(manifest.source, session.source)) {
    return absl::InvalidArgumentError(absl::StrCat(
        field, ".source: model '", session.model_name, "' is trained for source skeleton '",
        manifest.source.name, "' and this skeleton's joints differ"));
  }
  if (!manifest.target.any) {
    if (!has_target) session.target = manifest.target.skeleton;
  } else if (!has_target) {
    return absl::InvalidArgumentError(absl::StrCat(field, ".target: required: model '",
                                                   session.model_name,
                                                   "' is conditioned on the target skeleton"));
  }
  // The reference poses the client sent, decoded first: a skeleton whose
  // names no rule knows is read by its shape in them too (bones along X make
  // its rest pose a line).
  std::optional<Motion> source_pose, target_pose;
  for (const auto& [name, given, pose, skeleton, motion] :
       {std::tuple{".source_reference_pose", open.has_source_reference_pose(),
                   &open.source_reference_pose(), &session.source, &source_pose},
        std::tuple{".target_reference_pose", open.has_target_reference_pose(),
                   &open.target_reference_pose(), &session.target, &target_pose}}) {
    if (!given) continue;
    Motion decoded;
    if (absl::Status s = FrameFromProto(*pose, *skeleton, &decoded, field + name); !s.ok()) {
      return s;
    }
    *motion = std::move(decoded);
  }
  absl::StatusOr<JointMap> source_map =
      MapSessionSkeleton(session.source, manifest.source, open.source_joint_map(),
                         field + ".source", field + ".source_joint_map",
                         source_pose ? &*source_pose : nullptr);
  if (!source_map.ok()) return source_map.status();
  absl::StatusOr<JointMap> target_map =
      MapSessionSkeleton(session.target, manifest.target, open.target_joint_map(),
                         field + ".target", field + ".target_joint_map",
                         target_pose ? &*target_pose : nullptr);
  if (!target_map.ok()) return target_map.status();
  RetargetStreamOptions options;
  options.fps = session.fps;
  options.plant_feet = request->plant_feet;
  // Reference poses from the poses the client sent (else the stream finds
  // them from the zero poses).
  for (const auto& [name, motion, skeleton, map, reference] :
       {std::tuple{".source_reference_pose", &source_pose, &session.source, &*source_map,
                   &options.source_reference},
        std::tuple{".target_reference_pose", &target_pose, &session.target, &*target_map,
                   &options.target_reference}}) {
    if (!motion->has_value()) continue;
    absl::StatusOr<ReferencePose> found =
        FindReferencePose(*skeleton, *map, &**motion, ReferenceOptions{0});
    if (!found.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(field, name, ": ", found.status().message()));
    }
    *reference = *std::move(found);
  }
  absl::StatusOr<std::unique_ptr<RetargetStream>> stream = RetargetStream::Create(
      session.model, session.source, *source_map, session.target, *target_map, options);
  if (!stream.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(field, ": ", stream.status().message()));
  }
  session.stream = *std::move(stream);
  session.opened.set_model(session.model_name);
  session.opened.set_version(manifest.version);
  absl::StatusOr<v1::Skeleton> target_proto = SkeletonToProto(session.target);
  if (!target_proto.ok()) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ".target: ", target_proto.status().message()));
  }
  *session.opened.mutable_target() = *std::move(target_proto);
  session.opened.set_device(session.model->device().str());
  session.opened.set_feet_planted(options.plant_feet);
  if (!session.stream->source_side().identity()) {
    session.opened.set_source_reference(session.stream->source_side().reference().description);
  }
  session.opened.set_source_mapping(ShapeMappingNote(*source_map));
  session.opened.set_target_mapping(ShapeMappingNote(*target_map));
  if (!session.stream->target_side().identity()) {
    session.opened.set_target_reference(session.stream->target_side().reference().description);
  }
  if (session.model->config().trust()) {
    session.opened.set_correction_trust(static_cast<float>(session.stream->trust().trust));
    session.opened.set_correction_note(session.stream->trust().outside);
  }
  return session;
}

}  // namespace retarget
