#include "model/core/gltf.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <cstring>
#include <exception>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <optional>
#include <set>
#include <string_view>
#include <utility>

#include <glm/gtc/quaternion.hpp>
#include <glm/mat3x3.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "model/core/status_macros.h"
#include "nlohmann/json.hpp"

// libtinygltf.so already holds the implementation, so only the declarations
// are included here (defining TINYGLTF_IMPLEMENTATION would duplicate symbols).
#include <tiny_gltf.h>

namespace retarget {
namespace {

namespace fs = std::filesystem;

// ---------------------------------------------------------------- transforms

Transform Inverse(const Transform& t) {
  // Exact for uniform scale, which is all Compose() handles exactly anyway.
  Transform inv;
  inv.scale = 1.0 / t.scale;
  inv.rotation = glm::conjugate(t.rotation);
  inv.translation = inv.scale * (inv.rotation * -t.translation);
  return inv;
}

bool IsIdentity(const Transform& t) {
  constexpr double kEps = 1e-12;
  const glm::dvec3 d = glm::abs(t.scale - glm::dvec3(1.0));
  return glm::length(t.translation) < kEps && d.x < kEps && d.y < kEps && d.z < kEps &&
         std::abs(std::abs(t.rotation.w) - 1.0) < kEps;
}

bool Finite(const Transform& t) {
  for (int i = 0; i < 3; ++i) {
    if (!std::isfinite(t.translation[i]) || !std::isfinite(t.scale[i])) return false;
  }
  return std::isfinite(t.rotation.w) && std::isfinite(t.rotation.x) &&
         std::isfinite(t.rotation.y) && std::isfinite(t.rotation.z);
}

Transform DecomposeMatrix(const std::vector<double>& m) {
  // Column-major 4x4; the upper 3x3 is R * S with positive scale unless the
  // determinant is negative, in which case X takes the sign.
  Transform t;
  t.translation = glm::dvec3(m[12], m[13], m[14]);
  glm::dvec3 c0(m[0], m[1], m[2]), c1(m[4], m[5], m[6]), c2(m[8], m[9], m[10]);
  t.scale = glm::dvec3(glm::length(c0), glm::length(c1), glm::length(c2));
  if (glm::dot(glm::cross(c0, c1), c2) < 0.0) t.scale.x = -t.scale.x;
  if (t.scale.x == 0.0 || t.scale.y == 0.0 || t.scale.z == 0.0) return t;
  const glm::dmat3 r(c0 / t.scale.x, c1 / t.scale.y, c2 / t.scale.z);
  t.rotation = glm::normalize(glm::quat_cast(r));
  return t;
}

// ------------------------------------------------------------------- loading

class TinyLoader {
 public:
  TinyLoader() {
    // Images are never needed to move bones; leaving them undecoded keeps
    // loading fast and lets the writer pass them through untouched.
    loader_.SetImageLoader(&SkipImage, nullptr);
  }
  tinygltf::TinyGLTF& get() { return loader_; }

 private:
  static bool SkipImage(tinygltf::Image*, const int, std::string*, std::string*, int, int,
                        const unsigned char*, int, void*) {
    return true;
  }
  tinygltf::TinyGLTF loader_;
};

// Draco-compressed primitives (BrainStem) have an index accessor without a
// bufferView, which tinygltf 2.7 rejects although the data is never needed to
// move bones. The "indices" of such primitives are hidden from tinygltf and
// put back after loading, so a written character keeps its compressed mesh.
struct HiddenIndices {
  int mesh, primitive, accessor;
};

std::vector<HiddenIndices> HideDracoIndices(std::vector<unsigned char>* bytes) {
  std::vector<HiddenIndices> hidden;
  const bool glb = bytes->size() >= 20 && std::memcmp(bytes->data(), "glTF", 4) == 0;
  size_t json_begin = 0, json_size = bytes->size();
  if (glb) {
    uint32_t length;
    std::memcpy(&length, bytes->data() + 12, 4);
    if (length > bytes->size() - 20) return hidden;
    json_begin = 20;
    json_size = length;
  }
  const char* text = reinterpret_cast<const char*>(bytes->data()) + json_begin;
  if (std::string_view(text, json_size).find("KHR_draco_mesh_compression") ==
      std::string_view::npos) {
    return hidden;
  }
  nlohmann::json doc = nlohmann::json::parse(text, text + json_size, nullptr, false);
  if (doc.is_discarded() || !doc.is_object() || !doc.contains("meshes") ||
      !doc["meshes"].is_array() || !doc.contains("accessors") || !doc["accessors"].is_array()) {
    return hidden;
  }
  const nlohmann::json& accessors = doc["accessors"];
  for (size_t m = 0; m < doc["meshes"].size(); ++m) {
    nlohmann::json& mesh = doc["meshes"][m];
    if (!mesh.is_object() || !mesh.contains("primitives") || !mesh["primitives"].is_array()) {
      continue;
    }
    for (size_t p = 0; p < mesh["primitives"].size(); ++p) {
      nlohmann::json& prim = mesh["primitives"][p];
      if (!prim.is_object() || !prim.contains("indices") || !prim["indices"].is_number_integer() ||
          !prim.contains("extensions") || !prim["extensions"].is_object() ||
          !prim["extensions"].contains("KHR_draco_mesh_compression")) {
        continue;
      }
      const int64_t index = prim["indices"].get<int64_t>();
      if (index < 0 || index >= static_cast<int64_t>(accessors.size()) ||
          !accessors[index].is_object() || accessors[index].contains("bufferView")) {
        continue;
      }
      hidden.push_back({static_cast<int>(m), static_cast<int>(p), static_cast<int>(index)});
      prim.erase("indices");
    }
  }
  if (hidden.empty()) return hidden;
  std::string json = doc.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  if (!glb) {
    bytes->assign(json.begin(), json.end());
    return hidden;
  }
  while (json.size() % 4 != 0) json.push_back(' ');
  std::vector<unsigned char> out(bytes->begin(), bytes->begin() + 12);
  const uint32_t length = static_cast<uint32_t>(json.size());
  out.insert(out.end(), reinterpret_cast<const unsigned char*>(&length),
             reinterpret_cast<const unsigned char*>(&length) + 4);
  out.insert(out.end(), bytes->begin() + 16, bytes->begin() + 20);  // "JSON"
  out.insert(out.end(), json.begin(), json.end());
  out.insert(out.end(), bytes->begin() + 20 + json_size, bytes->end());
  const uint32_t total = static_cast<uint32_t>(out.size());
  std::memcpy(out.data() + 8, &total, 4);
  *bytes = std::move(out);
  return hidden;
}

absl::Status LoadModel(const std::string& path, tinygltf::Model* model) {
  std::error_code ec;
  if (!fs::is_regular_file(path, ec)) {
    return absl::NotFoundError(absl::StrCat(path, ": no such glTF file"));
  }
  std::ifstream in(path, std::ios::binary);
  std::vector<unsigned char> bytes((std::istreambuf_iterator<char>(in)),
                                   std::istreambuf_iterator<char>());
  if (!in.good() && !in.eof()) {
    return absl::PermissionDeniedError(absl::StrCat(path, ": cannot read the file"));
  }
  if (bytes.empty()) return absl::InvalidArgumentError(absl::StrCat(path, ": file is empty"));
  const std::vector<HiddenIndices> hidden = HideDracoIndices(&bytes);
  std::string err, warn;
  bool ok = false;
  TinyLoader loader;
  const std::string base_dir = fs::path(path).parent_path().string();
  // The content, not the extension, tells GLB from JSON.
  if (bytes.size() >= 4 && std::memcmp(bytes.data(), "glTF", 4) == 0) {
    ok = loader.get().LoadBinaryFromMemory(model, &err, &warn, bytes.data(),
                                           static_cast<unsigned int>(bytes.size()), base_dir);
  } else {
    ok = loader.get().LoadASCIIFromString(model, &err, &warn,
                                          reinterpret_cast<const char*>(bytes.data()),
                                          static_cast<unsigned int>(bytes.size()), base_dir);
  }
  if (!ok) {
    while (!err.empty() && err.back() == '\n') err.pop_back();
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": not a valid glTF/GLB file: ", err.empty() ? "parse failed" : err));
  }
  for (const HiddenIndices& h : hidden) {
    if (h.mesh < static_cast<int>(model->meshes.size()) &&
        h.primitive < static_cast<int>(model->meshes[h.mesh].primitives.size())) {
      model->meshes[h.mesh].primitives[h.primitive].indices = h.accessor;
    }
  }
  return absl::OkStatus();
}

// ----------------------------------------------------------------- accessors

int ComponentsIn(int type) {
  switch (type) {
    case TINYGLTF_TYPE_SCALAR:
      return 1;
    case TINYGLTF_TYPE_VEC2:
      return 2;
    case TINYGLTF_TYPE_VEC3:
      return 3;
    case TINYGLTF_TYPE_VEC4:
      return 4;
    case TINYGLTF_TYPE_MAT4:
      return 16;
    default:
      return 0;
  }
}

std::string TypeName(int type) {
  switch (type) {
    case TINYGLTF_TYPE_SCALAR:
      return "SCALAR";
    case TINYGLTF_TYPE_VEC2:
      return "VEC2";
    case TINYGLTF_TYPE_VEC3:
      return "VEC3";
    case TINYGLTF_TYPE_VEC4:
      return "VEC4";
    case TINYGLTF_TYPE_MAT4:
      return "MAT4";
    default:
      return absl::StrCat("type ", type);
  }
}

// Reads accessor `index` as doubles (count * components), converting
// normalized integers as the spec says. `what` prefixes messages.
absl::StatusOr<std::vector<double>> ReadAccessor(const tinygltf::Model& model, int index,
                                                 int want_type, const std::string& what) {
  if (index < 0 || index >= static_cast<int>(model.accessors.size())) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: accessor %d does not exist (%d accessors)", what, index,
                        static_cast<int>(model.accessors.size())));
  }
  const tinygltf::Accessor& acc = model.accessors[index];
  const std::string where = absl::StrFormat("%s: accessor %d", what, index);
  if (acc.type != want_type) {
    return absl::InvalidArgumentError(absl::StrFormat("%s has type %s, expected %s", where,
                                                      TypeName(acc.type), TypeName(want_type)));
  }
  if (acc.sparse.isSparse) {
    return absl::UnimplementedError(absl::StrCat(where, " is sparse, which is not supported"));
  }
  const int comps = ComponentsIn(want_type);
  int csize = 0;
  switch (acc.componentType) {
    case TINYGLTF_COMPONENT_TYPE_FLOAT:
      csize = 4;
      break;
    case TINYGLTF_COMPONENT_TYPE_BYTE:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
      csize = acc.normalized ? 1 : 0;
      break;
    case TINYGLTF_COMPONENT_TYPE_SHORT:
    case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT:
      csize = acc.normalized ? 2 : 0;
      break;
    default:
      break;
  }
  if (csize == 0) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s has component type %d%s; expected float or normalized integers", where,
                        acc.componentType, acc.normalized ? " (normalized)" : ""));
  }
  if (acc.count > (size_t{1} << 28)) {
    return absl::InvalidArgumentError(absl::StrFormat("%s count %d is implausibly large", where,
                                                      static_cast<int64_t>(acc.count)));
  }
  std::vector<double> out(acc.count * comps, 0.0);
  if (acc.bufferView < 0) return out;  // No data: all zeros, as the spec says.
  if (acc.bufferView >= static_cast<int>(model.bufferViews.size())) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s refers to missing bufferView %d", where, acc.bufferView));
  }
  const tinygltf::BufferView& view = model.bufferViews[acc.bufferView];
  if (view.buffer < 0 || view.buffer >= static_cast<int>(model.buffers.size())) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s: bufferView %d refers to missing buffer %d", where, acc.bufferView, view.buffer));
  }
  const std::vector<unsigned char>& data = model.buffers[view.buffer].data;
  const uint64_t elem = static_cast<uint64_t>(csize) * comps;
  const uint64_t stride = view.byteStride != 0 ? view.byteStride : elem;
  const uint64_t view_end = static_cast<uint64_t>(view.byteOffset) + view.byteLength;
  const uint64_t need = acc.count == 0 ? 0 : acc.byteOffset + stride * (acc.count - 1) + elem;
  if (view_end > data.size() || need > view.byteLength) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s (%d x %s) does not fit in bufferView %d (%d bytes) / buffer %d (%d bytes)", where,
        static_cast<int64_t>(acc.count), TypeName(acc.type), acc.bufferView,
        static_cast<int64_t>(view.byteLength), view.buffer, static_cast<int64_t>(data.size())));
  }
  const unsigned char* base = data.data() + view.byteOffset + acc.byteOffset;
  for (size_t i = 0; i < acc.count; ++i) {
    const unsigned char* p = base + i * stride;
    for (int c = 0; c < comps; ++c) {
      const unsigned char* q = p + c * csize;
      double v = 0.0;
      switch (acc.componentType) {
        case TINYGLTF_COMPONENT_TYPE_FLOAT: {
          float f;
          std::memcpy(&f, q, 4);
          v = f;
          break;
        }
        case TINYGLTF_COMPONENT_TYPE_BYTE:
          v = std::max(static_cast<int8_t>(*q) / 127.0, -1.0);
          break;
        case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
          v = *q / 255.0;
          break;
        case TINYGLTF_COMPONENT_TYPE_SHORT: {
          int16_t s;
          std::memcpy(&s, q, 2);
          v = std::max(s / 32767.0, -1.0);
          break;
        }
        default: {
          uint16_t s;
          std::memcpy(&s, q, 2);
          v = s / 65535.0;
          break;
        }
      }
      if (!std::isfinite(v)) {
        return absl::InvalidArgumentError(
            absl::StrFormat("%s element %d has a non-finite value", where, static_cast<int>(i)));
      }
      out[i * comps + c] = v;
    }
  }
  return out;
}

// --------------------------------------------------------------------- nodes

// Unique, non-empty names for every node: the node name, "joint_<i>" when
// unnamed, "<name>_<i>" for a repeated name. Reader and writer share it so
// that unnamed joints (BrainStem) still match by name.
std::vector<std::string> NodeNames(const tinygltf::Model& model) {
  std::map<std::string, int> uses;
  for (const tinygltf::Node& node : model.nodes) {
    if (!node.name.empty()) ++uses[node.name];
  }
  std::vector<std::string> names(model.nodes.size());
  std::set<std::string> taken;
  for (size_t i = 0; i < model.nodes.size(); ++i) {
    const std::string& name = model.nodes[i].name;
    std::string candidate = name.empty()     ? absl::StrCat("joint_", i)
                            : uses[name] > 1 ? absl::StrCat(name, "_", i)
                                             : name;
    while (taken.count(candidate) || (candidate != name && uses.count(candidate))) {
      candidate += "_";
    }
    taken.insert(candidate);
    names[i] = candidate;
  }
  return names;
}

struct NodeTree {
  std::vector<int> parent;
  std::vector<Transform> local;
  std::vector<std::string> names;

  Transform World(int node) const {
    Transform t = local[node];
    for (int p = parent[node]; p >= 0; p = parent[p]) t = Compose(local[p], t);
    return t;
  }
  // Composition of the nodes strictly between `ancestor` (-1 = above all) and
  // `node`, i.e. what lies between the two in the hierarchy.
  Transform Between(int ancestor, int node) const {
    Transform t;
    for (int p = parent[node]; p >= 0 && p != ancestor; p = parent[p]) t = Compose(local[p], t);
    return t;
  }
};

absl::StatusOr<NodeTree> BuildNodeTree(const tinygltf::Model& model, const std::string& path) {
  const int n = static_cast<int>(model.nodes.size());
  NodeTree tree;
  tree.parent.assign(n, -1);
  tree.local.resize(n);
  tree.names = NodeNames(model);
  for (int i = 0; i < n; ++i) {
    const tinygltf::Node& node = model.nodes[i];
    for (int child : node.children) {
      if (child < 0 || child >= n || child == i) {
        return absl::InvalidArgumentError(absl::StrFormat("%s: node %d '%s' has invalid child %d",
                                                          path, i, tree.names[i], child));
      }
      if (tree.parent[child] != -1) {
        return absl::InvalidArgumentError(
            absl::StrFormat("%s: node %d '%s' has two parents (%d and %d)", path, child,
                            tree.names[child], tree.parent[child], i));
      }
      tree.parent[child] = i;
    }
    Transform& t = tree.local[i];
    if (node.matrix.size() == 16) {
      t = DecomposeMatrix(node.matrix);
    } else {
      if (node.translation.size() == 3) {
        t.translation = glm::dvec3(node.translation[0], node.translation[1], node.translation[2]);
      }
      if (node.rotation.size() == 4) {
        t.rotation =
            glm::dquat(node.rotation[3], node.rotation[0], node.rotation[1], node.rotation[2]);
        const double len = glm::length(t.rotation);
        if (!(len > 1e-12)) {
          return absl::InvalidArgumentError(absl::StrFormat(
              "%s: node %d '%s' has a zero rotation quaternion", path, i, tree.names[i]));
        }
        t.rotation = t.rotation / len;
      }
      if (node.scale.size() == 3) {
        t.scale = glm::dvec3(node.scale[0], node.scale[1], node.scale[2]);
      }
    }
    if (!Finite(t)) {
      return absl::InvalidArgumentError(
          absl::StrFormat("%s: node %d '%s' has a non-finite transform", path, i, tree.names[i]));
    }
  }
  // A cycle would make the parent walk loop forever.
  for (int i = 0; i < n; ++i) {
    int steps = 0;
    for (int p = tree.parent[i]; p >= 0; p = tree.parent[p]) {
      if (++steps > n) {
        return absl::InvalidArgumentError(
            absl::StrFormat("%s: node %d '%s' is part of a cycle", path, i, tree.names[i]));
      }
    }
  }
  return tree;
}

// ------------------------------------------------------------------ samplers

enum class Interp { kLinear, kStep, kCubic };
enum class Path { kTranslation, kRotation, kScale, kWeights };

struct Track {
  Path path = Path::kTranslation;
  Interp interp = Interp::kLinear;
  std::vector<double> times;
  std::vector<double> values;  // components per key; 3 blocks per key for cubic
  int comps = 3;
};

// Samples a track at time t into out[0..comps).
void Sample(const Track& tr, double t, double* out) {
  const int c = tr.comps;
  const size_t n = tr.times.size();
  const int blocks = tr.interp == Interp::kCubic ? 3 : 1;
  const int value_block = tr.interp == Interp::kCubic ? 1 : 0;
  auto value = [&](size_t k, int block, int i) { return tr.values[(k * blocks + block) * c + i]; };
  if (n == 1 || t <= tr.times.front() || t >= tr.times.back()) {
    const size_t k = (n == 1 || t <= tr.times.front()) ? 0 : n - 1;
    for (int i = 0; i < c; ++i) out[i] = value(k, value_block, i);
  } else {
    const size_t k = std::upper_bound(tr.times.begin(), tr.times.end(), t) - tr.times.begin() - 1;
    const double t0 = tr.times[k], t1 = tr.times[k + 1];
    const double dt = t1 - t0;
    const double s = (t - t0) / dt;
    switch (tr.interp) {
      case Interp::kStep:
        for (int i = 0; i < c; ++i) out[i] = value(k, 0, i);
        break;
      case Interp::kLinear:
        if (tr.path == Path::kRotation) {
          const glm::dquat a(value(k, 0, 3), value(k, 0, 0), value(k, 0, 1), value(k, 0, 2));
          const glm::dquat b(value(k + 1, 0, 3), value(k + 1, 0, 0), value(k + 1, 0, 1),
                             value(k + 1, 0, 2));
          const glm::dquat q = glm::slerp(a, b, s);  // shortest arc, as viewers do
          out[0] = q.x, out[1] = q.y, out[2] = q.z, out[3] = q.w;
        } else {
          for (int i = 0; i < c; ++i) out[i] = value(k, 0, i) * (1 - s) + value(k + 1, 0, i) * s;
        }
        break;
      case Interp::kCubic: {
        // glTF cubic Hermite: keys hold (in-tangent, value, out-tangent);
        // tangents are per second, hence the dt factors.
        const double s2 = s * s, s3 = s2 * s;
        const double h00 = 2 * s3 - 3 * s2 + 1, h10 = s3 - 2 * s2 + s;
        const double h01 = -2 * s3 + 3 * s2, h11 = s3 - s2;
        for (int i = 0; i < c; ++i) {
          out[i] = h00 * value(k, 1, i) + h10 * dt * value(k, 2, i) + h01 * value(k + 1, 1, i) +
                   h11 * dt * value(k + 1, 0, i);
        }
        break;
      }
    }
  }
  if (tr.path == Path::kRotation) {
    const double len =
        std::sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2] + out[3] * out[3]);
    if (len > 1e-12) {
      for (int i = 0; i < 4; ++i) out[i] /= len;
    } else {
      out[0] = out[1] = out[2] = 0.0, out[3] = 1.0;
    }
  }
}

std::string AnimationLabel(const tinygltf::Model& model, int index) {
  const std::string& name = model.animations[index].name;
  return name.empty() ? absl::StrCat("animation ", index)
                      : absl::StrFormat("animation %d '%s'", index, name);
}

// Reads and validates one channel's sampler. `label` names file, animation
// and channel for messages.
absl::StatusOr<Track> ReadTrack(const tinygltf::Model& model, const tinygltf::Animation& anim,
                                const tinygltf::AnimationChannel& channel,
                                const std::string& label) {
  Track tr;
  if (channel.target_path == "translation") {
    tr.path = Path::kTranslation;
  } else if (channel.target_path == "rotation") {
    tr.path = Path::kRotation;
  } else if (channel.target_path == "scale") {
    tr.path = Path::kScale;
  } else if (channel.target_path == "weights") {
    tr.path = Path::kWeights;
  } else {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: unknown target path '%s'", label, channel.target_path));
  }
  if (channel.sampler < 0 || channel.sampler >= static_cast<int>(anim.samplers.size())) {
    return absl::InvalidArgumentError(absl::StrFormat("%s: sampler %d does not exist (%d samplers)",
                                                      label, channel.sampler,
                                                      static_cast<int>(anim.samplers.size())));
  }
  const tinygltf::AnimationSampler& sampler = anim.samplers[channel.sampler];
  if (sampler.interpolation.empty() || sampler.interpolation == "LINEAR") {
    tr.interp = Interp::kLinear;
  } else if (sampler.interpolation == "STEP") {
    tr.interp = Interp::kStep;
  } else if (sampler.interpolation == "CUBICSPLINE") {
    tr.interp = Interp::kCubic;
  } else {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: unknown interpolation '%s'", label, sampler.interpolation));
  }
  ASSIGN_OR_RETURN(tr.times, ReadAccessor(model, sampler.input, TINYGLTF_TYPE_SCALAR,
                                          absl::StrCat(label, ": input (times)")));
  if (tr.times.empty()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: input accessor %d has no keyframes", label, sampler.input));
  }
  for (size_t k = 1; k < tr.times.size(); ++k) {
    if (!(tr.times[k] > tr.times[k - 1])) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s: input accessor %d times are not strictly increasing (key %d: %g after %g)", label,
          sampler.input, static_cast<int>(k), tr.times[k], tr.times[k - 1]));
    }
  }
  if (tr.path == Path::kWeights) return tr;  // Morph weights are not read.
  tr.comps = tr.path == Path::kRotation ? 4 : 3;
  ASSIGN_OR_RETURN(tr.values, ReadAccessor(model, sampler.output,
                                           tr.comps == 4 ? TINYGLTF_TYPE_VEC4 : TINYGLTF_TYPE_VEC3,
                                           absl::StrCat(label, ": output")));
  const size_t keys = tr.times.size() * (tr.interp == Interp::kCubic ? 3 : 1);
  if (tr.values.size() != keys * tr.comps) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "%s: output accessor %d has %d elements but input accessor %d has %d keys%s", label,
        sampler.output, static_cast<int>(tr.values.size() / tr.comps), sampler.input,
        static_cast<int>(tr.times.size()),
        tr.interp == Interp::kCubic ? " (CUBICSPLINE needs 3 per key)" : ""));
  }
  if (tr.path == Path::kRotation && tr.interp != Interp::kCubic) {
    for (size_t k = 0; k < tr.times.size(); ++k) {
      const double* q = &tr.values[k * 4];
      if (!(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3] > 1e-12)) {
        return absl::InvalidArgumentError(
            absl::StrFormat("%s: output accessor %d key %d is a zero quaternion", label,
                            sampler.output, static_cast<int>(k)));
      }
    }
  }
  return tr;
}

std::string ChannelLabel(const std::string& path, const tinygltf::Model& model, int anim,
                         int channel) {
  return absl::StrFormat("%s: %s channel %d", path, AnimationLabel(model, anim), channel);
}

// Time range over every channel of animation `index`.
absl::StatusOr<std::pair<double, double>> AnimationRange(const tinygltf::Model& model, int index,
                                                         const std::string& path) {
  const tinygltf::Animation& anim = model.animations[index];
  double first = 0.0, last = 0.0;
  bool any = false;
  for (size_t c = 0; c < anim.channels.size(); ++c) {
    const std::string label = ChannelLabel(path, model, index, static_cast<int>(c));
    ASSIGN_OR_RETURN(const Track tr, ReadTrack(model, anim, anim.channels[c], label));
    first = any ? std::min(first, tr.times.front()) : tr.times.front();
    last = any ? std::max(last, tr.times.back()) : tr.times.back();
    any = true;
  }
  return std::make_pair(first, last);
}

// Index chosen by name, else by decimal index; -1 when neither matches.
int Choose(const std::vector<std::string>& names, const std::string& wanted) {
  if (wanted.empty()) return names.empty() ? -1 : 0;
  for (size_t i = 0; i < names.size(); ++i) {
    if (names[i] == wanted) return static_cast<int>(i);
  }
  if (wanted.size() < 9 &&
      std::all_of(wanted.begin(), wanted.end(), [](char ch) { return ch >= '0' && ch <= '9'; })) {
    const int i = std::stoi(wanted);
    if (i < static_cast<int>(names.size())) return i;
  }
  return -1;
}

std::string ListNames(const std::vector<std::string>& names) {
  if (names.empty()) return "none";
  std::vector<std::string> items;
  for (size_t i = 0; i < names.size(); ++i) {
    items.push_back(absl::StrFormat("%d '%s'", static_cast<int>(i), names[i]));
  }
  return absl::StrJoin(items, ", ");
}

// ------------------------------------------------------------------- reading

absl::StatusOr<GltfContents> ListGltfImpl(const std::string& path) {
  tinygltf::Model model;
  RETURN_IF_ERROR(LoadModel(path, &model));
  GltfContents contents;
  for (const tinygltf::Skin& skin : model.skins) {
    contents.skins.push_back({skin.name, static_cast<int>(skin.joints.size())});
  }
  for (size_t a = 0; a < model.animations.size(); ++a) {
    ASSIGN_OR_RETURN(const auto range, AnimationRange(model, static_cast<int>(a), path));
    contents.animations.push_back({model.animations[a].name, range.second - range.first});
  }
  return contents;
}

absl::StatusOr<Animation> ReadGltfImpl(const std::string& path, const GltfReadOptions& options) {
  if (!(options.fps > 0.0) || !std::isfinite(options.fps)) {
    return absl::InvalidArgumentError(absl::StrFormat("fps %g is not positive", options.fps));
  }
  tinygltf::Model model;
  RETURN_IF_ERROR(LoadModel(path, &model));
  ASSIGN_OR_RETURN(const NodeTree tree, BuildNodeTree(model, path));

  std::vector<std::string> skin_names;
  for (const tinygltf::Skin& skin : model.skins) skin_names.push_back(skin.name);
  const int skin_index = Choose(skin_names, options.skin);
  if (skin_index < 0) {
    return absl::NotFoundError(
        absl::StrFormat("%s: no skin '%s'; skins: %s", path, options.skin, ListNames(skin_names)));
  }
  const tinygltf::Skin& skin = model.skins[skin_index];
  const std::string skin_label = absl::StrFormat("%s: skin %d '%s'", path, skin_index, skin.name);
  if (skin.joints.empty()) return absl::InvalidArgumentError(skin_label + " has no joints");

  // node -> position in skin.joints
  std::map<int, int> in_skin;
  for (size_t i = 0; i < skin.joints.size(); ++i) {
    const int node = skin.joints[i];
    if (node < 0 || node >= static_cast<int>(model.nodes.size())) {
      return absl::InvalidArgumentError(
          absl::StrFormat("%s joint %d refers to missing node %d", skin_label, i, node));
    }
    if (!in_skin.emplace(node, static_cast<int>(i)).second) {
      return absl::InvalidArgumentError(
          absl::StrFormat("%s lists node %d '%s' twice", skin_label, node, tree.names[node]));
    }
  }
  // Nearest ancestor that is a joint, per joint node.
  auto joint_parent = [&](int node) {
    for (int p = tree.parent[node]; p >= 0; p = tree.parent[p]) {
      if (in_skin.count(p)) return p;
    }
    return -1;
  };
  // Parents-first order that keeps the skin's order where it already is one.
  std::vector<int> order;  // nodes
  std::map<int, int> joint_of_node;
  for (int node : skin.joints) {
    std::vector<int> chain;
    for (int n = node; n >= 0 && !joint_of_node.count(n); n = joint_parent(n)) chain.push_back(n);
    for (auto it = chain.rbegin(); it != chain.rend(); ++it) {
      joint_of_node[*it] = static_cast<int>(order.size());
      order.push_back(*it);
    }
  }

  Animation result;
  result.source = path;
  Skeleton& skeleton = result.skeleton;
  // What each joint's local transform is pre-multiplied by (non-joint nodes in
  // between, or a root's ancestors relative to root_parent); nullopt = nothing.
  std::vector<std::optional<Transform>> pre(order.size());
  bool have_root = false;
  for (size_t j = 0; j < order.size(); ++j) {
    const int node = order[j];
    const int pnode = joint_parent(node);
    Joint joint;
    joint.name = tree.names[node];
    joint.parent = pnode < 0 ? -1 : joint_of_node.at(pnode);
    joint.rest = tree.local[node];
    Transform between = tree.Between(pnode, node);
    if (pnode < 0) {
      if (!have_root) {
        skeleton.root_parent = between;
        have_root = true;
      }
      between = Compose(Inverse(skeleton.root_parent), between);
    }
    if (!IsIdentity(between)) {
      pre[j] = between;
      joint.rest = Compose(between, joint.rest);
    }
    skeleton.joints.push_back(std::move(joint));
  }
  if (absl::Status s = skeleton.Validate(); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(skin_label, ": ", s.message()));
  }

  std::vector<std::string> anim_names;
  for (const tinygltf::Animation& anim : model.animations) anim_names.push_back(anim.name);
  Motion& motion = result.motion;
  motion.fps = options.fps;
  motion.joint_count = skeleton.size();
  if (model.animations.empty() && options.animation.empty()) {
    motion = RestMotion(skeleton, 1, options.fps);
    return result;
  }
  const int anim_index = Choose(anim_names, options.animation);
  if (anim_index < 0) {
    return absl::NotFoundError(absl::StrFormat("%s: no animation '%s'; animations: %s", path,
                                               options.animation, ListNames(anim_names)));
  }
  const tinygltf::Animation& anim = model.animations[anim_index];
  // Per joint, its tracks by path (null = keep rest).
  std::vector<std::array<std::optional<Track>, 3>> tracks(order.size());
  double first = 0.0, last = 0.0;
  bool any = false;
  bool scale_animated = false;
  for (size_t c = 0; c < anim.channels.size(); ++c) {
    const tinygltf::AnimationChannel& channel = anim.channels[c];
    const std::string label = ChannelLabel(path, model, anim_index, static_cast<int>(c));
    if (channel.target_node < -1 || channel.target_node >= static_cast<int>(model.nodes.size())) {
      return absl::InvalidArgumentError(
          absl::StrFormat("%s targets node %d, which does not exist (%d nodes)", label,
                          channel.target_node, static_cast<int>(model.nodes.size())));
    }
    ASSIGN_OR_RETURN(Track tr, ReadTrack(model, anim, channel, label));
    first = any ? std::min(first, tr.times.front()) : tr.times.front();
    last = any ? std::max(last, tr.times.back()) : tr.times.back();
    any = true;
    const auto joint = joint_of_node.find(channel.target_node);
    if (tr.path == Path::kWeights || joint == joint_of_node.end()) continue;
    if (tr.path == Path::kScale) scale_animated = true;
    tracks[joint->second][static_cast<int>(tr.path)] = std::move(tr);
  }
  // Key times written at 1/fps come back as floats, so allow a little slack
  // before dropping the final frame.
  const int frames = 1 + static_cast<int>(std::floor((last - first) * options.fps + 1e-3));
  bool need_scales = scale_animated;
  for (const Joint& joint : skeleton.joints) {
    if (joint.rest.scale != glm::dvec3(1.0)) need_scales = true;
  }
  const size_t total = static_cast<size_t>(frames) * order.size();
  motion.translations.resize(total);
  motion.rotations.resize(total);
  if (need_scales) motion.scales.resize(total);
  double v[4];
  for (int f = 0; f < frames; ++f) {
    const double t = first + f / options.fps;
    for (size_t j = 0; j < order.size(); ++j) {
      Transform local = tree.local[order[j]];
      if (const auto& tr = tracks[j][0]) {
        Sample(*tr, t, v);
        local.translation = glm::dvec3(v[0], v[1], v[2]);
      }
      if (const auto& tr = tracks[j][1]) {
        Sample(*tr, t, v);
        local.rotation = glm::dquat(v[3], v[0], v[1], v[2]);
      }
      if (const auto& tr = tracks[j][2]) {
        Sample(*tr, t, v);
        local.scale = glm::dvec3(v[0], v[1], v[2]);
      }
      if (pre[j]) local = Compose(*pre[j], local);
      const size_t i = static_cast<size_t>(f) * order.size() + j;
      motion.translations[i] = local.translation;
      motion.rotations[i] = local.rotation;
      if (need_scales) motion.scales[i] = local.scale;
    }
  }
  return result;
}

// ------------------------------------------------------------------- writing

struct JointTrack {
  int node = -1;
  std::vector<glm::dvec3> translations;
  std::vector<glm::dquat> rotations;
  std::vector<glm::dvec3> scales;  // empty = no scale channel
};

bool IsGlb(const std::string& path) { return fs::path(path).extension() == ".glb"; }

absl::Status CheckOutPath(const std::string& out_path) {
  const std::string ext = fs::path(out_path).extension().string();
  if (ext != ".glb" && ext != ".gltf") {
    return absl::InvalidArgumentError(
        absl::StrCat(out_path, ": output must end in .glb or .gltf, not '", ext, "'"));
  }
  const fs::path dir = fs::path(out_path).parent_path();
  std::error_code ec;
  if (!dir.empty() && !fs::is_directory(dir, ec)) {
    return absl::NotFoundError(
        absl::StrCat(out_path, ": directory ", dir.string(), " does not exist"));
  }
  return absl::OkStatus();
}

absl::Status CheckAnimation(const Animation& animation) {
  if (absl::Status s = animation.skeleton.Validate(); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(animation.source, ": ", s.message()));
  }
  if (absl::Status s = animation.motion.Validate(animation.skeleton); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(animation.source, ": ", s.message()));
  }
  if (animation.motion.frame_count() == 0) {
    return absl::InvalidArgumentError(absl::StrCat(animation.source, ": motion has no frames"));
  }
  return absl::OkStatus();
}

template <typename T>
void AppendBytes(std::vector<unsigned char>* data, const T& value) {
  const auto* p = reinterpret_cast<const unsigned char*>(&value);
  data->insert(data->end(), p, p + sizeof(T));
}

// Appends one LINEAR animation to `model`, its data at the end of buffer 0.
void AddAnimation(tinygltf::Model* model, const std::string& name, double fps, int frames,
                  const std::vector<JointTrack>& tracks) {
  if (model->buffers.empty()) model->buffers.emplace_back();
  std::vector<unsigned char>& data = model->buffers[0].data;
  while (data.size() % 4 != 0) data.push_back(0);
  const size_t view_offset = data.size();
  const int view_index = static_cast<int>(model->bufferViews.size());

  auto add_accessor = [&](int type, size_t count, size_t offset) {
    tinygltf::Accessor acc;
    acc.bufferView = view_index;
    acc.byteOffset = offset - view_offset;
    acc.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
    acc.type = type;
    acc.count = count;
    model->accessors.push_back(acc);
    return static_cast<int>(model->accessors.size()) - 1;
  };

  const size_t times_offset = data.size();
  for (int f = 0; f < frames; ++f) AppendBytes(&data, static_cast<float>(f / fps));
  const int times = add_accessor(TINYGLTF_TYPE_SCALAR, frames, times_offset);
  // The spec requires min/max on animation inputs.
  model->accessors[times].minValues = {0.0};
  model->accessors[times].maxValues = {static_cast<float>((frames - 1) / fps)};

  tinygltf::Animation anim;
  anim.name = name;
  auto add_channel = [&](int node, const char* path, int output) {
    tinygltf::AnimationSampler sampler;
    sampler.input = times;
    sampler.output = output;
    sampler.interpolation = "LINEAR";
    anim.samplers.push_back(sampler);
    tinygltf::AnimationChannel channel;
    channel.sampler = static_cast<int>(anim.samplers.size()) - 1;
    channel.target_node = node;
    channel.target_path = path;
    anim.channels.push_back(channel);
  };
  for (const JointTrack& tr : tracks) {
    size_t offset = data.size();
    for (const glm::dvec3& t : tr.translations) {
      for (int i = 0; i < 3; ++i) AppendBytes(&data, static_cast<float>(t[i]));
    }
    add_channel(tr.node, "translation", add_accessor(TINYGLTF_TYPE_VEC3, frames, offset));
    offset = data.size();
    glm::dquat prev(1.0, 0.0, 0.0, 0.0);
    for (glm::dquat q : tr.rotations) {
      // Keep neighbours on one hemisphere so any slerp, shortest-arc or not,
      // interpolates the short way.
      if (glm::dot(prev, q) < 0.0) q = -q;
      prev = q;
      for (double c : {q.x, q.y, q.z, q.w}) AppendBytes(&data, static_cast<float>(c));
    }
    add_channel(tr.node, "rotation", add_accessor(TINYGLTF_TYPE_VEC4, frames, offset));
    if (!tr.scales.empty()) {
      offset = data.size();
      for (const glm::dvec3& s : tr.scales) {
        for (int i = 0; i < 3; ++i) AppendBytes(&data, static_cast<float>(s[i]));
      }
      add_channel(tr.node, "scale", add_accessor(TINYGLTF_TYPE_VEC3, frames, offset));
    }
  }
  tinygltf::BufferView view;
  view.buffer = 0;
  view.byteOffset = view_offset;
  view.byteLength = data.size() - view_offset;
  model->bufferViews.push_back(view);
  model->animations.push_back(std::move(anim));
}

bool KeepImageAsIs(const std::string*, const std::string*, const tinygltf::Image*, bool,
                   std::string*, void*) {
  // Returning false keeps the image's original URI (or bufferView).
  return false;
}

absl::Status SaveModel(tinygltf::Model* model, const std::string& out_path) {
  // Every buffer's bytes are in memory: dropping the URIs makes GLB output put
  // buffer 0 in the BIN chunk and .gltf output embed all buffers.
  for (tinygltf::Buffer& buffer : model->buffers) buffer.uri.clear();
  model->asset.version = "2.0";
  if (model->asset.generator.empty()) model->asset.generator = "retarget";
  tinygltf::TinyGLTF writer;
  writer.SetImageWriter(&KeepImageAsIs, nullptr);
  const bool glb = IsGlb(out_path);
  if (!writer.WriteGltfSceneToFile(model, out_path, /*embedImages=*/false,
                                   /*embedBuffers=*/true, /*prettyPrint=*/!glb,
                                   /*writeBinary=*/glb)) {
    return absl::InternalError(absl::StrCat(out_path, ": could not write the glTF file"));
  }
  return absl::OkStatus();
}

absl::Status WriteGltfOntoCharacterImpl(const Animation& animation,
                                        const std::string& character_path,
                                        const std::string& out_path,
                                        const GltfWriteOptions& options) {
  RETURN_IF_ERROR(CheckAnimation(animation));
  RETURN_IF_ERROR(CheckOutPath(out_path));
  tinygltf::Model model;
  RETURN_IF_ERROR(LoadModel(character_path, &model));
  ASSIGN_OR_RETURN(const NodeTree tree, BuildNodeTree(model, character_path));

  // Skin joints win over other nodes of the same name.
  std::map<std::string, int> node_by_name;
  for (const tinygltf::Skin& skin : model.skins) {
    for (int node : skin.joints) {
      if (node >= 0 && node < static_cast<int>(model.nodes.size())) {
        node_by_name.emplace(tree.names[node], node);
      }
    }
  }
  for (size_t n = 0; n < model.nodes.size(); ++n) {
    node_by_name.emplace(tree.names[n], static_cast<int>(n));
  }
  const Skeleton& skeleton = animation.skeleton;
  const Motion& motion = animation.motion;
  std::vector<int> node_of(skeleton.size(), -1);
  std::map<int, int> joint_of_node;
  for (int j = 0; j < skeleton.size(); ++j) {
    const auto it = node_by_name.find(skeleton.joints[j].name);
    if (it == node_by_name.end() || joint_of_node.count(it->second)) continue;
    node_of[j] = it->second;
    joint_of_node[it->second] = j;
  }
  if (joint_of_node.empty()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("%s: no joint of %s matches a node of the character by name",
                        character_path, animation.source));
  }

  // How each matched joint's local transform maps onto its node (nullopt =
  // as is): the animation's local is relative to its parent joint (or to
  // root_parent), the node's to its parent node.
  std::vector<std::optional<Transform>> pre(skeleton.size());
  for (int j = 0; j < skeleton.size(); ++j) {
    const int node = node_of[j];
    if (node < 0) continue;
    int matched_ancestor = -1;
    for (int p = tree.parent[node]; p >= 0; p = tree.parent[p]) {
      if (joint_of_node.count(p)) {
        matched_ancestor = p;
        break;
      }
    }
    const int parent = skeleton.joints[j].parent;
    Transform between;
    if (matched_ancestor >= 0 && joint_of_node.at(matched_ancestor) == parent) {
      between = Inverse(tree.Between(matched_ancestor, node));
    } else if (matched_ancestor < 0 && parent < 0) {
      between = Compose(Inverse(tree.Between(-1, node)), skeleton.root_parent);
    } else {
      continue;  // The hierarchies differ here; the local is the best guess.
    }
    if (!IsIdentity(between)) pre[j] = between;
  }

  const int frames = motion.frame_count();
  std::vector<JointTrack> tracks;
  for (int j = 0; j < skeleton.size(); ++j) {
    if (node_of[j] < 0) continue;
    JointTrack tr;
    tr.node = node_of[j];
    for (int f = 0; f < frames; ++f) {
      Transform local = motion.Local(skeleton, f, j);
      if (pre[j]) local = Compose(*pre[j], local);
      tr.translations.push_back(local.translation);
      tr.rotations.push_back(local.rotation);
      if (!motion.scales.empty()) tr.scales.push_back(local.scale);
    }
    tracks.push_back(std::move(tr));
  }
  auto& anims = model.animations;
  if (!options.keep_existing_animations) anims.clear();
  anims.erase(std::remove_if(
                  anims.begin(), anims.end(),
                  [&](const tinygltf::Animation& a) { return a.name == options.animation_name; }),
              anims.end());
  AddAnimation(&model, options.animation_name, motion.fps, frames, tracks);
  return SaveModel(&model, out_path);
}

absl::Status WriteGltfSkeletonImpl(const Animation& animation, const std::string& out_path,
                                   const GltfWriteOptions& options) {
  RETURN_IF_ERROR(CheckAnimation(animation));
  RETURN_IF_ERROR(CheckOutPath(out_path));
  const Skeleton& skeleton = animation.skeleton;
  const Motion& motion = animation.motion;
  tinygltf::Model model;
  tinygltf::Scene scene;
  tinygltf::Skin skin;
  skin.name = "skeleton";
  auto set_trs = [](const Transform& t, tinygltf::Node* node) {
    node->translation = {t.translation.x, t.translation.y, t.translation.z};
    node->rotation = {t.rotation.x, t.rotation.y, t.rotation.z, t.rotation.w};
    if (t.scale != glm::dvec3(1.0)) node->scale = {t.scale.x, t.scale.y, t.scale.z};
  };
  for (int j = 0; j < skeleton.size(); ++j) {
    tinygltf::Node node;
    node.name = skeleton.joints[j].name;
    set_trs(skeleton.joints[j].rest, &node);
    model.nodes.push_back(node);
    skin.joints.push_back(j);
  }
  const bool parent_node = !IsIdentity(skeleton.root_parent);
  if (parent_node) {
    tinygltf::Node node;
    node.name = "root_parent";
    while (skeleton.Find(node.name) >= 0) node.name += "_";
    set_trs(skeleton.root_parent, &node);
    model.nodes.push_back(node);
    scene.nodes.push_back(skeleton.size());
  }
  for (int j = 0; j < skeleton.size(); ++j) {
    const int parent = skeleton.joints[j].parent;
    if (parent >= 0) {
      model.nodes[parent].children.push_back(j);
    } else if (parent_node) {
      model.nodes[skeleton.size()].children.push_back(j);
    } else {
      scene.nodes.push_back(j);
    }
  }
  model.scenes.push_back(scene);
  model.defaultScene = 0;
  model.skins.push_back(skin);

  const int frames = motion.frame_count();
  std::vector<JointTrack> tracks;
  for (int j = 0; j < skeleton.size(); ++j) {
    JointTrack tr;
    tr.node = j;
    for (int f = 0; f < frames; ++f) {
      const Transform local = motion.Local(skeleton, f, j);
      tr.translations.push_back(local.translation);
      tr.rotations.push_back(local.rotation);
      if (!motion.scales.empty()) tr.scales.push_back(local.scale);
    }
    tracks.push_back(std::move(tr));
  }
  AddAnimation(&model, options.animation_name, motion.fps, frames, tracks);
  return SaveModel(&model, out_path);
}

// tinygltf parses JSON with nlohmann::json, which may throw; nothing escapes.
template <typename F>
auto NoThrow(const std::string& path, F&& f) -> decltype(f()) {
  try {
    return f();
  } catch (const std::exception& e) {
    return absl::InternalError(absl::StrCat(path, ": unexpected error: ", e.what()));
  } catch (...) {
    return absl::InternalError(absl::StrCat(path, ": unexpected error"));
  }
}

}  // namespace

absl::StatusOr<GltfContents> ListGltf(const std::string& path) {
  return NoThrow(path, [&] { return ListGltfImpl(path); });
}

absl::StatusOr<Animation> ReadGltf(const std::string& path, const GltfReadOptions& options) {
  return NoThrow(path, [&] { return ReadGltfImpl(path, options); });
}

absl::Status WriteGltfOntoCharacter(const Animation& animation, const std::string& character_path,
                                    const std::string& out_path, const GltfWriteOptions& options) {
  return NoThrow(out_path, [&] {
    return WriteGltfOntoCharacterImpl(animation, character_path, out_path, options);
  });
}

absl::Status WriteGltfSkeleton(const Animation& animation, const std::string& out_path,
                               const GltfWriteOptions& options) {
  return NoThrow(out_path, [&] { return WriteGltfSkeletonImpl(animation, out_path, options); });
}

}  // namespace retarget
