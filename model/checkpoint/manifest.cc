#include "model/checkpoint/manifest.h"

#include <cmath>
#include <utility>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/ascii.h"
#include "absl/strings/str_cat.h"
#include "model/checkpoint/model_name.h"
#include "model/core/canonical_skeleton.h"
#include "model/core/status_macros.h"

namespace retarget {
namespace {

using nlohmann::json;

const char* TypeName(const json& j) { return j.type_name(); }

// Reads typed fields of one JSON object; errors read
// "<source>: field '<path>': <problem>".
class FieldReader {
 public:
  FieldReader(const json& object, std::string_view source, std::string prefix = "")
      : object_(object), source_(source), prefix_(std::move(prefix)) {}

  const std::string& source() const { return source_; }

  absl::Status Error(std::string_view field_view, absl::string_view problem) const {
    const std::string field(field_view);
    return absl::InvalidArgumentError(
        absl::StrCat(source_, ": field '", prefix_, field, "': ", problem));
  }

  absl::StatusOr<const json*> Get(std::string_view field) const {
    auto it = object_.find(std::string(field));
    if (it == object_.end()) return Error(field, "missing");
    return &*it;
  }
  bool Has(std::string_view field) const { return object_.contains(std::string(field)); }

  absl::StatusOr<int64_t> Int(std::string_view field) const {
    ASSIGN_OR_RETURN(const json* j, Get(field));
    if (!j->is_number_integer()) {
      return Error(field, absl::StrCat("expected an integer, got ", TypeName(*j)));
    }
    return j->get<int64_t>();
  }
  absl::StatusOr<std::string> String(std::string_view field) const {
    ASSIGN_OR_RETURN(const json* j, Get(field));
    if (!j->is_string()) return Error(field, absl::StrCat("expected a string, got ", TypeName(*j)));
    return j->get<std::string>();
  }
  absl::StatusOr<json> Object(std::string_view field) const {
    ASSIGN_OR_RETURN(const json* j, Get(field));
    if (!j->is_object()) {
      return Error(field, absl::StrCat("expected an object, got ", TypeName(*j)));
    }
    return *j;
  }
  // A fixed-size array of finite numbers.
  absl::StatusOr<std::vector<double>> Numbers(std::string_view field, size_t size) const {
    ASSIGN_OR_RETURN(const json* j, Get(field));
    if (!j->is_array() || j->size() != size) {
      return Error(field, absl::StrCat("expected an array of ", size, " numbers"));
    }
    std::vector<double> out;
    for (const json& v : *j) {
      if (!v.is_number() || !std::isfinite(v.get<double>())) {
        return Error(field, absl::StrCat("expected an array of ", size, " finite numbers"));
      }
      out.push_back(v.get<double>());
    }
    return out;
  }

 private:
  const json& object_;
  std::string source_;
  std::string prefix_;
};

json Vec3(const glm::dvec3& v) { return json::array({v.x, v.y, v.z}); }
json Quat(const glm::dquat& q) { return json::array({q.w, q.x, q.y, q.z}); }

json TransformToJson(const Transform& t) {
  json j = json::object();
  j["translation"] = Vec3(t.translation);
  j["rotation"] = Quat(t.rotation);
  j["scale"] = Vec3(t.scale);
  return j;
}

absl::StatusOr<Transform> TransformFromJson(const FieldReader& reader, const char* offset_field) {
  Transform t;
  ASSIGN_OR_RETURN(std::vector<double> offset, reader.Numbers(offset_field, 3));
  t.translation = glm::dvec3(offset[0], offset[1], offset[2]);
  if (reader.Has("rotation")) {
    ASSIGN_OR_RETURN(std::vector<double> q, reader.Numbers("rotation", 4));
    t.rotation = glm::dquat(q[0], q[1], q[2], q[3]);
  }
  if (reader.Has("scale")) {
    ASSIGN_OR_RETURN(std::vector<double> s, reader.Numbers("scale", 3));
    t.scale = glm::dvec3(s[0], s[1], s[2]);
  }
  return t;
}

bool IsIdentity(const Transform& t) {
  return t.translation == glm::dvec3(0.0) && t.rotation == glm::dquat(1.0, 0.0, 0.0, 0.0) &&
         t.scale == glm::dvec3(1.0);
}

json SkeletonSpecToJson(const SkeletonSpec& spec) {
  if (spec.any) return "any";
  json j = json::object();
  j["name"] = spec.name;
  json joints = json::array();
  for (const Joint& joint : spec.skeleton.joints) {
    json jj = json::object();
    jj["name"] = joint.name;
    jj["parent"] = joint.parent;
    jj["offset"] = Vec3(joint.rest.translation);
    jj["rotation"] = Quat(joint.rest.rotation);
    if (joint.rest.scale != glm::dvec3(1.0)) jj["scale"] = Vec3(joint.rest.scale);
    joints.push_back(std::move(jj));
  }
  j["joints"] = std::move(joints);
  if (!IsIdentity(spec.skeleton.root_parent)) {
    j["root_parent"] = TransformToJson(spec.skeleton.root_parent);
  }
  j["joint_map"] = spec.joint_map;
  return j;
}

absl::StatusOr<SkeletonSpec> SkeletonSpecFromJson(const FieldReader& parent, std::string_view field,
                                                  std::string_view source) {
  ASSIGN_OR_RETURN(const json* j, parent.Get(field));
  SkeletonSpec spec;
  if (j->is_string()) {
    if (j->get<std::string>() == "any") return spec;
    return parent.Error(field, "expected \"any\" or a skeleton object");
  }
  if (!j->is_object()) return parent.Error(field, "expected \"any\" or a skeleton object");
  spec.any = false;
  const std::string prefix = absl::StrCat(std::string(field), ".");
  FieldReader reader(*j, source, prefix);
  if (reader.Has("name")) {
    ASSIGN_OR_RETURN(spec.name, reader.String("name"));
  }
  ASSIGN_OR_RETURN(const json* joints, reader.Get("joints"));
  if (!joints->is_array() || joints->empty()) {
    return reader.Error("joints", "expected a non-empty array");
  }
  for (size_t i = 0; i < joints->size(); ++i) {
    const std::string joint_prefix = absl::StrCat(prefix, "joints[", i, "].");
    const json& jj = (*joints)[i];
    if (!jj.is_object()) return reader.Error(absl::StrCat("joints[", i, "]"), "expected an object");
    FieldReader joint_reader(jj, source, joint_prefix);
    Joint joint;
    ASSIGN_OR_RETURN(joint.name, joint_reader.String("name"));
    ASSIGN_OR_RETURN(int64_t joint_parent, joint_reader.Int("parent"));
    if (joint_parent < -1 || joint_parent >= static_cast<int64_t>(i)) {
      return joint_reader.Error("parent", "must be -1 or the index of an earlier joint");
    }
    joint.parent = static_cast<int>(joint_parent);
    ASSIGN_OR_RETURN(joint.rest, TransformFromJson(joint_reader, "offset"));
    spec.skeleton.joints.push_back(std::move(joint));
  }
  if (reader.Has("root_parent")) {
    ASSIGN_OR_RETURN(json root, reader.Object("root_parent"));
    FieldReader root_reader(root, source, absl::StrCat(prefix, "root_parent."));
    ASSIGN_OR_RETURN(spec.skeleton.root_parent, TransformFromJson(root_reader, "translation"));
  }
  if (absl::Status s = spec.skeleton.Validate(); !s.ok()) {
    return parent.Error(field, s.message());
  }
  ASSIGN_OR_RETURN(json map, reader.Object("joint_map"));
  for (const auto& [canonical, joint_name] : map.items()) {
    const std::string key = absl::StrCat("joint_map.", canonical);
    if (CanonicalIndex(canonical) < 0) {
      return reader.Error(key, "not a canonical joint name");
    }
    if (!joint_name.is_string()) return reader.Error(key, "expected a joint name string");
    const std::string name = joint_name.get<std::string>();
    if (spec.skeleton.Find(name) < 0) {
      return reader.Error(key, absl::StrCat("no joint '", name, "' in the skeleton"));
    }
    spec.joint_map[canonical] = name;
  }
  return spec;
}

bool IsPlainFileName(std::string_view name) {
  if (name.empty() || name == "." || name == "..") return false;
  for (char c : name) {
    if (!(absl::ascii_isalnum(c) || c == '-' || c == '_' || c == '.')) return false;
  }
  return true;
}

bool IsSha256Hex(std::string_view hex) {
  if (hex.size() != 64) return false;
  for (char c : hex) {
    if (!((c >= '0' && c <= '9') || (c >= 'a' && c <= 'f'))) return false;
  }
  return true;
}

}  // namespace

SkeletonSpec SkeletonSpec::Fixed(std::string name, const Skeleton& skeleton, const JointMap& map) {
  SkeletonSpec spec;
  spec.any = false;
  spec.name = std::move(name);
  for (const Joint& joint : skeleton.joints) {
    Joint copy;
    copy.name = joint.name;
    copy.parent = joint.parent;
    copy.rest = joint.rest;
    spec.skeleton.joints.push_back(std::move(copy));
  }
  spec.skeleton.root_parent = skeleton.root_parent;
  spec.joint_map = JointMapNames(skeleton, map);
  return spec;
}

std::map<std::string, std::string> JointMapNames(const Skeleton& skeleton, const JointMap& map) {
  std::map<std::string, std::string> names;
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    const int joint = map.bindings[c].joint;
    if (joint >= 0 && joint < skeleton.size()) {
      names[std::string(kCanonicalNames[c])] = skeleton.joints[joint].name;
    }
  }
  return names;
}

nlohmann::json ManifestToJson(const Manifest& m) {
  json j = json::object();
  j["format"] = "retarget.checkpoint";
  j["format_version"] = m.format_version;
  j["model_name"] = m.model_name;
  j["version"] = m.version;
  j["variant"] = m.variant;
  j["network_config"] = m.network_config;
  j["source"] = SkeletonSpecToJson(m.source);
  j["target"] = SkeletonSpecToJson(m.target);
  j["normalization"] = json::parse(NormalizationToJson(m.normalization));
  j["training_step"] = m.training_step;
  j["data"] = m.data;
  j["validation_scores"] = m.validation_scores;
  j["weights_file"] = m.weights_file;
  j["weights_sha256"] = m.weights_sha256;
  j["weights_size_bytes"] = m.weights_size_bytes;
  j["created_at"] = m.created_at;
  return j;
}

absl::StatusOr<Manifest> ManifestFromJson(const nlohmann::json& j, std::string_view source) {
  if (!j.is_object()) {
    return absl::InvalidArgumentError(
        absl::StrCat(std::string(source), ": expected a JSON object, got ", TypeName(j)));
  }
  FieldReader reader(j, source);
  Manifest m;
  ASSIGN_OR_RETURN(std::string format, reader.String("format"));
  if (format != "retarget.checkpoint") {
    return reader.Error("format",
                        absl::StrCat("expected \"retarget.checkpoint\", got \"", format, "\""));
  }
  ASSIGN_OR_RETURN(int64_t format_version, reader.Int("format_version"));
  if (format_version < 1 || format_version > kManifestFormatVersion) {
    return absl::FailedPreconditionError(
        absl::StrCat(std::string(source), ": checkpoint format_version ", format_version,
                     " is not supported (this build reads 1..", kManifestFormatVersion, ")"));
  }
  m.format_version = static_cast<int>(format_version);
  ASSIGN_OR_RETURN(m.model_name, reader.String("model_name"));
  if (absl::Status s = ValidateModelName(m.model_name); !s.ok()) {
    return reader.Error("model_name", s.message());
  }
  ASSIGN_OR_RETURN(m.version, reader.Int("version"));
  if (m.version < 1) return reader.Error("version", "must be >= 1");
  ASSIGN_OR_RETURN(m.variant, reader.String("variant"));
  if (m.variant.empty()) return reader.Error("variant", "is empty");
  ASSIGN_OR_RETURN(m.network_config, reader.Object("network_config"));
  ASSIGN_OR_RETURN(m.source, SkeletonSpecFromJson(reader, "source", source));
  ASSIGN_OR_RETURN(m.target, SkeletonSpecFromJson(reader, "target", source));
  ASSIGN_OR_RETURN(json normalization, reader.Object("normalization"));
  ASSIGN_OR_RETURN(m.normalization, NormalizationFromJson(normalization.dump(),
                                                          absl::StrCat(std::string(source),
                                                                       ": field 'normalization'")));
  ASSIGN_OR_RETURN(m.training_step, reader.Int("training_step"));
  if (m.training_step < 0) return reader.Error("training_step", "must be >= 0");
  ASSIGN_OR_RETURN(m.data, reader.Object("data"));
  ASSIGN_OR_RETURN(m.validation_scores, reader.Object("validation_scores"));
  ASSIGN_OR_RETURN(m.weights_file, reader.String("weights_file"));
  if (!IsPlainFileName(m.weights_file) || m.weights_file == kManifestFileName) {
    return reader.Error("weights_file", "must be a plain file name inside the version folder");
  }
  ASSIGN_OR_RETURN(m.weights_sha256, reader.String("weights_sha256"));
  if (!IsSha256Hex(m.weights_sha256)) {
    return reader.Error("weights_sha256", "expected 64 lowercase hex digits");
  }
  ASSIGN_OR_RETURN(m.weights_size_bytes, reader.Int("weights_size_bytes"));
  if (m.weights_size_bytes < 0) return reader.Error("weights_size_bytes", "must be >= 0");
  ASSIGN_OR_RETURN(m.created_at, reader.String("created_at"));
  return m;
}

absl::StatusOr<Manifest> ManifestFromText(std::string_view text, std::string_view source) {
  json j = json::parse(text.begin(), text.end(), nullptr, /*allow_exceptions=*/false);
  if (j.is_discarded()) {
    return absl::InvalidArgumentError(absl::StrCat(std::string(source), ": not valid JSON"));
  }
  return ManifestFromJson(j, source);
}

}  // namespace retarget
