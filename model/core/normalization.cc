#include "model/core/normalization.h"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "absl/strings/str_format.h"

namespace retarget {
namespace {

constexpr int kFormatVersion = 1;
constexpr char kFormatName[] = "retarget.normalization";
constexpr double kMinStd = 1e-8;
// Floors of a std that is not degenerate but tiny (see the header: why, and
// what they change on real data): a fraction of the root-mean-square std of its group (pose; root velocity x, y, z), and
// an absolute one for the yaw rate (rad/frame: 0.01 is 17-35 deg/s at 30-60 fps).
constexpr double kRelativeStdFloor = 0.1;
constexpr double kYawRateStdFloor = 0.01;
constexpr const char* kVelocityNames[kVelocityFeatureSize] = {"vx", "vy", "vz", "yaw_rate"};

absl::Status CheckField(const std::vector<double>& values, size_t size, const char* field,
                        bool is_std, std::string_view source) {
  const std::string prefix = source.empty() ? "" : absl::StrFormat("%s: ", source);
  if (values.size() != size) {
    return absl::InvalidArgumentError(absl::StrFormat("%sfield '%s' has %d values, expected %d",
                                                      prefix, field, values.size(), size));
  }
  for (size_t i = 0; i < values.size(); ++i) {
    if (!std::isfinite(values[i])) {
      return absl::InvalidArgumentError(
          absl::StrFormat("%sfield '%s'[%d] is not finite", prefix, field, i));
    }
    if (is_std && !(values[i] > 0.0)) {
      return absl::InvalidArgumentError(
          absl::StrFormat("%sfield '%s'[%d] = %g is not positive", prefix, field, i, values[i]));
    }
  }
  return absl::OkStatus();
}

absl::Status ValidateWithSource(const Normalization& n, std::string_view source) {
  absl::Status status = CheckField(n.pose_mean, kPoseFeatureSize, "pose_mean", false, source);
  if (status.ok()) status = CheckField(n.pose_std, kPoseFeatureSize, "pose_std", true, source);
  if (status.ok()) {
    status = CheckField(n.velocity_mean, kVelocityFeatureSize, "velocity_mean", false, source);
  }
  if (status.ok()) {
    status = CheckField(n.velocity_std, kVelocityFeatureSize, "velocity_std", true, source);
  }
  return status;
}

void Apply(const std::vector<double>& mean, const std::vector<double>& std_dev, float* values,
           int count, bool normalize) {
  for (int i = 0; i < count; ++i) {
    values[i] = normalize ? static_cast<float>((values[i] - mean[i]) / std_dev[i])
                          : static_cast<float>(values[i] * std_dev[i] + mean[i]);
  }
}

void ApplyFrames(const Normalization& n, float* x, size_t frames, bool normalize) {
  for (size_t f = 0; f < frames; ++f) {
    float* frame = x + f * kFrameFeatureSize;
    Apply(n.pose_mean, n.pose_std, frame, kPoseFeatureSize, normalize);
    Apply(n.velocity_mean, n.velocity_std, frame + kPoseFeatureSize, kVelocityFeatureSize,
          normalize);
  }
}

absl::Status CheckFrameSize(const std::vector<float>* x) {
  if (x->size() % kFrameFeatureSize != 0) {
    return absl::InvalidArgumentError(
        absl::StrFormat("feature vector of %d floats is not a whole number of %d-value frames",
                        x->size(), kFrameFeatureSize));
  }
  return absl::OkStatus();
}

absl::Status CheckSkeletonSize(const std::vector<float>* s) {
  if (s->size() != static_cast<size_t>(kPoseFeatureSize)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("skeleton vector has %d floats, expected %d", s->size(), kPoseFeatureSize));
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status Normalization::Validate() const { return ValidateWithSource(*this, ""); }

void Normalization::NormalizeFrames(float* x, size_t frames) const {
  ApplyFrames(*this, x, frames, true);
}
void Normalization::DenormalizeFrames(float* x, size_t frames) const {
  ApplyFrames(*this, x, frames, false);
}
void Normalization::NormalizeSkeleton(float* s) const {
  Apply(pose_mean, pose_std, s, kPoseFeatureSize, true);
}
void Normalization::DenormalizeSkeleton(float* s) const {
  Apply(pose_mean, pose_std, s, kPoseFeatureSize, false);
}
absl::Status Normalization::NormalizeFrames(std::vector<float>* x) const {
  if (absl::Status s = CheckFrameSize(x); !s.ok()) return s;
  NormalizeFrames(x->data(), x->size() / kFrameFeatureSize);
  return absl::OkStatus();
}
absl::Status Normalization::DenormalizeFrames(std::vector<float>* x) const {
  if (absl::Status s = CheckFrameSize(x); !s.ok()) return s;
  DenormalizeFrames(x->data(), x->size() / kFrameFeatureSize);
  return absl::OkStatus();
}
absl::Status Normalization::NormalizeSkeleton(std::vector<float>* s) const {
  if (absl::Status st = CheckSkeletonSize(s); !st.ok()) return st;
  NormalizeSkeleton(s->data());
  return absl::OkStatus();
}
absl::Status Normalization::DenormalizeSkeleton(std::vector<float>* s) const {
  if (absl::Status st = CheckSkeletonSize(s); !st.ok()) return st;
  DenormalizeSkeleton(s->data());
  return absl::OkStatus();
}

void NormalizationAccumulator::Moments::Add(double x, double w) {
  if (!(w > 0.0)) return;
  weight += w;
  const double delta = x - mean;
  mean += delta * (w / weight);
  m2 += w * delta * (x - mean);
}

NormalizationAccumulator::NormalizationAccumulator()
    : pose_(kPoseFeatureSize), velocity_(kVelocityFeatureSize) {}

void NormalizationAccumulator::AddFrames(const float* x, size_t frames) {
  for (size_t f = 0; f < frames; ++f) {
    const float* frame = x + f * kFrameFeatureSize;
    for (int i = 0; i < kPoseFeatureSize; ++i) pose_[i].Add(frame[i], 1.0);
    for (int i = 0; i < kVelocityFeatureSize; ++i) {
      velocity_[i].Add(frame[kPoseFeatureSize + i], 1.0);
    }
  }
}

void NormalizationAccumulator::AddSkeleton(const float* s, double weight) {
  for (int i = 0; i < kPoseFeatureSize; ++i) pose_[i].Add(s[i], weight);
}

void NormalizationAccumulator::AddClip(const ClipFeatures& clip) {
  AddFrames(clip.x.data(), clip.x.size() / kFrameFeatureSize);
  if (clip.s.size() == static_cast<size_t>(kPoseFeatureSize)) {
    AddSkeleton(clip.s.data(), 1.0);
  }
}

absl::StatusOr<Normalization> NormalizationAccumulator::Finish() const {
  if (velocity_[0].weight <= 0.0) {
    return absl::FailedPreconditionError("normalisation statistics: no frames were added");
  }
  Normalization n;
  // Means and raw stds; then, per group [begin, end), a constant component
  // (std < kMinStd) gets 1 and the others at least kRelativeStdFloor times the
  // RMS of the group's non-constant stds.
  auto finish = [](const std::vector<Moments>& moments, std::vector<double>* mean,
                   std::vector<double>* std_dev) {
    for (size_t i = 0; i < moments.size(); ++i) {
      (*mean)[i] = moments[i].mean;
      const double variance = moments[i].m2 / moments[i].weight;
      (*std_dev)[i] = variance > 0.0 ? std::sqrt(variance) : 0.0;
    }
  };
  auto floor_group = [](std::vector<double>* std_dev, size_t begin, size_t end,
                        double absolute_floor) {
    double sum = 0.0;
    int count = 0;
    for (size_t i = begin; i < end; ++i) {
      if ((*std_dev)[i] >= kMinStd) sum += (*std_dev)[i] * (*std_dev)[i], ++count;
    }
    const double floor =
        std::max(absolute_floor, count > 0 ? kRelativeStdFloor * std::sqrt(sum / count) : 0.0);
    for (size_t i = begin; i < end; ++i) {
      double& sd = (*std_dev)[i];
      sd = sd < kMinStd ? 1.0 : std::max(sd, floor);
    }
  };
  finish(pose_, &n.pose_mean, &n.pose_std);
  finish(velocity_, &n.velocity_mean, &n.velocity_std);
  floor_group(&n.pose_std, 0, n.pose_std.size(), 0.0);
  floor_group(&n.velocity_std, 0, 3, 0.0);
  floor_group(&n.velocity_std, 3, 4, kYawRateStdFloor);
  if (absl::Status status = n.Validate(); !status.ok()) return status;
  return n;
}

absl::StatusOr<Normalization> ComputeNormalization(const std::vector<ClipFeatures>& clips) {
  NormalizationAccumulator accumulator;
  for (const ClipFeatures& clip : clips) accumulator.AddClip(clip);
  return accumulator.Finish();
}

std::string NormalizationToJson(const Normalization& n) {
  nlohmann::json j;
  j["format"] = kFormatName;
  j["version"] = kFormatVersion;
  j["joint_count"] = kCanonicalJointCount;
  nlohmann::json names = nlohmann::json::array();
  for (std::string_view name : kCanonicalNames) names.push_back(std::string(name));
  j["joint_names"] = names;
  j["pose_axes"] = "joint-major x, y, z (p_t and s); Y up, facing +Z";
  nlohmann::json vnames = nlohmann::json::array();
  for (const char* name : kVelocityNames) vnames.push_back(name);
  j["velocity_names"] = vnames;
  j["pose_mean"] = n.pose_mean;
  j["pose_std"] = n.pose_std;
  j["velocity_mean"] = n.velocity_mean;
  j["velocity_std"] = n.velocity_std;
  return j.dump(1);
}

absl::StatusOr<Normalization> NormalizationFromJson(std::string_view text,
                                                    std::string_view source) {
  nlohmann::json j = nlohmann::json::parse(text.begin(), text.end(), nullptr,
                                           /*allow_exceptions=*/false);
  if (j.is_discarded()) {
    return absl::InvalidArgumentError(absl::StrFormat("%s: not valid JSON", source));
  }
  if (!j.is_object()) {
    return absl::InvalidArgumentError(absl::StrFormat("%s: expected a JSON object", source));
  }
  auto missing = [&](const char* field) {
    return absl::InvalidArgumentError(absl::StrFormat("%s: missing field '%s'", source, field));
  };
  if (!j.contains("format")) return missing("format");
  if (!j["format"].is_string() || j["format"].get<std::string>() != kFormatName) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: field 'format' is not \"%s\"", source, kFormatName));
  }
  if (!j.contains("version")) return missing("version");
  if (!j["version"].is_number_integer() || j["version"].get<int>() != kFormatVersion) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: field 'version' is %s, this build reads version %d", source,
                        j["version"].dump(), kFormatVersion));
  }
  if (!j.contains("joint_count")) return missing("joint_count");
  if (!j["joint_count"].is_number_integer() ||
      j["joint_count"].get<int>() != kCanonicalJointCount) {
    return absl::InvalidArgumentError(absl::StrFormat("%s: field 'joint_count' is %s, expected %d",
                                                      source, j["joint_count"].dump(),
                                                      kCanonicalJointCount));
  }
  Normalization n;
  struct Field {
    const char* name;
    std::vector<double>* values;
  };
  for (const Field& field :
       {Field{"pose_mean", &n.pose_mean}, Field{"pose_std", &n.pose_std},
        Field{"velocity_mean", &n.velocity_mean}, Field{"velocity_std", &n.velocity_std}}) {
    if (!j.contains(field.name)) return missing(field.name);
    const nlohmann::json& array = j[field.name];
    if (!array.is_array()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("%s: field '%s' is not an array", source, field.name));
    }
    field.values->clear();
    for (size_t i = 0; i < array.size(); ++i) {
      // NaN and infinities are written as null by JSON serialisers.
      if (!array[i].is_number()) {
        return absl::InvalidArgumentError(
            absl::StrFormat("%s: field '%s'[%d] is not a finite number (%s)", source, field.name, i,
                            array[i].dump()));
      }
      field.values->push_back(array[i].get<double>());
    }
  }
  if (absl::Status status = ValidateWithSource(n, source); !status.ok()) return status;
  return n;
}

absl::Status SaveNormalization(const Normalization& normalization, const std::string& path) {
  if (absl::Status status = normalization.Validate(); !status.ok()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: refusing to save: %s", path, status.message()));
  }
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out)
    return absl::PermissionDeniedError(absl::StrFormat("%s: cannot open for writing", path));
  out << NormalizationToJson(normalization) << "\n";
  out.close();
  if (!out) return absl::DataLossError(absl::StrFormat("%s: write failed", path));
  return absl::OkStatus();
}

absl::StatusOr<Normalization> LoadNormalization(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrFormat("%s: cannot open", path));
  std::stringstream buffer;
  buffer << in.rdbuf();
  return NormalizationFromJson(buffer.str(), path);
}

}  // namespace retarget
