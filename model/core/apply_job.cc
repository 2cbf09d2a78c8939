#include "model/core/apply_job.h"

#include <algorithm>
#include <filesystem>
#include <tuple>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_replace.h"
#include "model/core/conformed_skeleton.h"
#include "model/core/copy_retarget.h"
#include "model/core/status_macros.h"

namespace retarget {

absl::StatusOr<RetargetMethod> ParseRetargetMethod(const std::string& name) {
  if (name == "copy") return RetargetMethod::kCopy;
  if (name == "model") return RetargetMethod::kModel;
  return absl::InvalidArgumentError(
      absl::StrFormat("unknown method '%s' (available: copy, model)", name));
}

absl::Status ApplyJob::Validate() const {
  const std::pair<const char*, const std::string*> inputs[] = {{"source", &source_path},
                                                               {"target", &target_path}};
  for (const auto& [label, path] : inputs) {
    if (path->empty())
      return absl::InvalidArgumentError(absl::StrFormat("no %s file given", label));
    if (!std::filesystem::is_regular_file(*path)) {
      return absl::NotFoundError(absl::StrFormat("%s file '%s' does not exist", label, *path));
    }
    RETURN_IF_ERROR(FormatOfPath(*path).status());
  }
  if (out_path.empty()) return absl::InvalidArgumentError("no output file given");
  if (method == RetargetMethod::kModel && !model_retargeter) {
    return absl::InvalidArgumentError("method 'model' needs a model (--model MODELS_DIR/<name>)");
  }
  RETURN_IF_ERROR(FormatOfPath(out_path).status());
  for (const auto& [side, frame, pose] :
       {std::tuple{"source", source_reference_frame, &source_reference_pose_path},
        std::tuple{"target", target_reference_frame, &target_reference_pose_path}}) {
    if (frame >= 0 && !pose->empty()) {
      return absl::InvalidArgumentError(absl::StrCat("give the ", side, "'s reference frame or its "
                                                     "reference pose file, not both"));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<Motion> ReferencePoseFromFile(const Skeleton& skeleton, const std::string& path,
                                             const MotionReadOptions& options) {
  ASSIGN_OR_RETURN(const Animation file, ReadMotionFile(path, options));
  const auto refuse = [&](const std::string& why) {
    return absl::InvalidArgumentError(
        absl::StrCat("reference pose file '", path, "': ", why));
  };
  if (file.skeleton.size() != skeleton.size()) {
    return refuse(absl::StrCat("its skeleton has ", file.skeleton.size(), " joints, the file's ",
                               skeleton.size(), " (it must be the same rig)"));
  }
  for (int j = 0; j < skeleton.size(); ++j) {
    if (file.skeleton.joints[j].name != skeleton.joints[j].name) {
      return refuse(absl::StrCat("joint ", j, " is '", file.skeleton.joints[j].name, "', not '",
                                 skeleton.joints[j].name, "' (it must be the same rig)"));
    }
  }
  if (file.motion.frame_count() == 0) return refuse("it has no frame");
  Motion pose = file.motion;
  TruncateFrames(&pose, 1);
  return pose;
}

absl::StatusOr<JointMap> MapSkeleton(const Animation& animation, const std::string& joint_map_path,
                                     const std::string& label, const std::string& joint_map_flag) {
  UserJointMap user_map;
  if (!joint_map_path.empty()) {
    ASSIGN_OR_RETURN(user_map, ReadUserJointMap(joint_map_path));
  }
  absl::StatusOr<JointMap> map = MapToCanonical(animation.skeleton, user_map, &animation.motion);
  if (!map.ok()) {
    return absl::Status(map.status().code(),
                        absl::StrFormat("%s: %s", label,
                                        absl::StrReplaceAll(map.status().message(),
                                                            {{"--joint-map", joint_map_flag}})));
  }
  return map;
}

absl::StatusOr<Animation> ApplyJob::Run() const {
  RETURN_IF_ERROR(Validate());
  ASSIGN_OR_RETURN(const Animation source, ReadMotionFile(source_path, source_options));
  ASSIGN_OR_RETURN(const Animation target, ReadMotionFile(target_path, target_options));
  ASSIGN_OR_RETURN(
      const JointMap source_map,
      MapSkeleton(source, source_joint_map_path,
                  absl::StrFormat("source file '%s'", source_path), "--source-joint-map"));
  ASSIGN_OR_RETURN(
      const JointMap target_map,
      MapSkeleton(target, target_joint_map_path,
                  absl::StrFormat("target file '%s'", target_path), "--target-joint-map"));
  // Every method works in the project's conventions: both sides conformed to
  // their reference poses, the result restored onto the target's own rest.
  const std::string source_label = absl::StrFormat("source file '%s'", source_path);
  const std::string target_label = absl::StrFormat("target file '%s'", target_path);
  const auto reference_of = [](const Animation& animation, const JointMap& map, int frame,
                                const std::string& pose_path, const MotionReadOptions& options,
                                const std::string& label) -> absl::StatusOr<ReferencePose> {
    ReferenceOptions reference_options{frame};
    absl::StatusOr<Motion> pose;
    if (!pose_path.empty()) {
      // The file's pose; the clip still gives its floor and how its feet lie flat.
      pose = ReferencePoseFromFile(animation.skeleton, pose_path, options);
      if (!pose.ok()) return Prefixed(pose.status(), label);
      reference_options.pose = &*pose;
    }
    absl::StatusOr<ReferencePose> reference =
        FindReferencePose(animation.skeleton, map, &animation.motion, reference_options);
    if (!reference.ok()) return Prefixed(reference.status(), label);
    return reference;
  };
  ASSIGN_OR_RETURN(const ReferencePose source_reference,
                   reference_of(source, source_map, source_reference_frame,
                                source_reference_pose_path, source_options, source_label));
  ASSIGN_OR_RETURN(const ReferencePose target_reference,
                   reference_of(target, target_map, target_reference_frame,
                                target_reference_pose_path, target_options, target_label));
  ASSIGN_OR_RETURN(const ConformedPair pair,
                   ConformPair(source.skeleton, source_map, source_reference, target.skeleton,
                               target_map, target_reference));
  const ConformedSkeleton& source_conformed = pair.source;
  const ConformedSkeleton& target_conformed = pair.target;
  // A skeleton mapped by its shape is an assumption the user should see.
  for (const auto& [label, map] :
       {std::pair{&source_label, &source_map}, std::pair{&target_label, &target_map}}) {
    const bool by_shape = std::any_of(map->bindings.begin(), map->bindings.end(),
                                      [](const CanonicalBinding& b) { return b.rule == "shape"; });
    if (note && by_shape && !map->notes.empty()) note(absl::StrCat(*label, ": ", map->notes.front()));
  }
  for (const auto& [label, side] : {std::pair{&source_label, &source_conformed},
                                    std::pair{&target_label, &target_conformed}}) {
    if (note && !side->identity()) note(absl::StrCat(*label, ": reference pose ", side->reference().description));
  }
  Animation conformed;
  conformed.skeleton = source_conformed.skeleton();
  conformed.motion = source_conformed.Conform(source.motion);
  conformed.source = source_path;
  const Skeleton& to = target_conformed.skeleton();
  const JointMap& to_map = target_conformed.map();
  Motion motion;
  switch (method) {
    case RetargetMethod::kCopy: {
      ASSIGN_OR_RETURN(motion, CopyRetarget(conformed, source_conformed.map(), to, to_map));
      break;
    }
    case RetargetMethod::kModel: {
      ASSIGN_OR_RETURN(motion, model_retargeter(conformed, source_conformed.map(), to, to_map));
      break;
    }
  }
  if (plant_feet) {
    RETURN_IF_ERROR(
        PlantFeet(conformed, source_conformed.map(), to, to_map, planting, &motion));
  }
  Animation result;
  result.skeleton = target.skeleton;
  result.source = source_path;
  result.motion = target_conformed.Restore(motion);
  const std::filesystem::path out_dir = std::filesystem::path(out_path).parent_path();
  std::error_code ec;
  if (!out_dir.empty()) std::filesystem::create_directories(out_dir, ec);
  RETURN_IF_ERROR(WriteMotionFile(result, out_path, target_path));
  return result;
}

}  // namespace retarget
