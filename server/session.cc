#include "server/session.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "model/core/joint_map.h"
#include "model/nn/retarget_model.h"
#include "model/nn/stream_retargeter.h"
#include "proto/convert/proto_convert.h"
#include "server/model_repository.h"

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

// `sent`: the caller's map from OpenSession (wins when given); else the
// model's own map for a fixed skeleton; else automatic. Mapping errors name
// the field a gRPC caller can send (`map_field`), not the CLI's flag.
absl::StatusOr<JointMap> MapSpec(const Skeleton& skeleton, const SkeletonSpec& spec,
                                 const google::protobuf::Map<std::string, std::string>& sent,
                                 const std::string& field, const std::string& map_field) {
  absl::StatusOr<JointMap> map;
  if (!sent.empty()) {
    map = MapToCanonical(skeleton, UserJointMap(sent.begin(), sent.end()));
  } else if (spec.any || spec.joint_map.empty()) {
    map = MapToCanonical(skeleton);
  } else {
    map = MapToCanonical(skeleton, spec.joint_map);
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

}  // namespace

Session::Session() = default;
Session::~Session() = default;
Session::Session(Session&&) noexcept = default;
Session& Session::operator=(Session&&) noexcept = default;

absl::StatusOr<Session> OpenRetargetSession(const ModelRepository& repository,
                                            const v1::OpenSession& open, const std::string& field,
                                            int max_joints) {
  for (const auto& [name, skeleton] :
       {std::pair{".source", &open.source()}, std::pair{".target", &open.target()}}) {
    if (skeleton->joints_size() > max_joints) {
      return absl::ResourceExhaustedError(
          absl::StrCat(field, name, ": ", skeleton->joints_size(),
                       " joints, more than the limit of ", max_joints, " (--max-joints)"));
    }
  }
  Session session;
  const double fps = open.fps() == 0.0 ? 30.0 : open.fps();
  if (!std::isfinite(fps) || fps <= 0.0 || fps > 1000.0) {
    return absl::InvalidArgumentError(
        absl::StrCat(field, ".fps: ", open.fps(), " is not in (0, 1000]"));
  }
  session.fps = fps;
  absl::StatusOr<Skeleton> source = SkeletonFromProto(open.source(), field + ".source");
  if (!source.ok()) return source.status();
  session.source = *std::move(source);
  const bool has_target = open.target().joints_size() > 0;
  if (has_target) {
    absl::StatusOr<Skeleton> target = SkeletonFromProto(open.target(), field + ".target");
    if (!target.ok()) return target.status();
    session.target = *std::move(target);
  }

  if (!open.model().empty()) {
    absl::StatusOr<std::shared_ptr<const RetargetModel>> model =
        repository.Get(open.model(), open.version());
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
  absl::StatusOr<JointMap> source_map =
      MapSpec(session.source, manifest.source, open.source_joint_map(), field + ".source",
              field + ".source_joint_map");
  if (!source_map.ok()) return source_map.status();
  absl::StatusOr<JointMap> target_map =
      MapSpec(session.target, manifest.target, open.target_joint_map(), field + ".target",
              field + ".target_joint_map");
  if (!target_map.ok()) return target_map.status();
  RetargetStreamOptions options;
  options.fps = fps;
  switch (open.contacts()) {
    case v1::FOOT_CONTACTS_DEFAULT:
      options.plant_feet = kPlantFeetByDefault;
      break;
    case v1::FOOT_CONTACTS_ON:
      options.plant_feet = true;
      break;
    case v1::FOOT_CONTACTS_OFF:
      options.plant_feet = false;
      break;
    default:
      return absl::InvalidArgumentError(absl::StrCat(
          field, ".contacts: unknown value ", static_cast<int>(open.contacts()),
          " (FOOT_CONTACTS_DEFAULT, FOOT_CONTACTS_ON or FOOT_CONTACTS_OFF)"));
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
  if (session.model->config().trust()) {
    session.opened.set_correction_trust(static_cast<float>(session.stream->trust().trust));
    session.opened.set_correction_note(session.stream->trust().outside);
  }
  return session;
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
