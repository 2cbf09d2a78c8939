#include "model/core/joint_map.h"

#include <algorithm>
#include <cctype>
#include <fstream>
#include <set>
#include <sstream>
#include <string_view>

#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "model/core/forward_kinematics.h"
#include "model/core/humanoid_topology.h"
#include "model/core/status_macros.h"

namespace retarget {
namespace {

// A joint name reduced to a side and a lower-case base: "mixamorig:LeftUpLeg"
// -> ('L', "upleg"), "CC_Base_L_Thigh" -> ('L', "thigh"), "lShin" -> ('L', "shin"),
// "UpperLeg_L" -> ('L', "upperleg"), "Spine1" -> (0, "spine1").
struct ParsedName {
  char side = 0;  // 'L', 'R' or 0
  std::string base;
};

bool StartsWith(std::string_view s, std::string_view prefix) {
  return s.size() >= prefix.size() && s.substr(0, prefix.size()) == prefix;
}
bool EndsWith(std::string_view s, std::string_view suffix) {
  return s.size() >= suffix.size() && s.substr(s.size() - suffix.size()) == suffix;
}
bool IsUpper(char c) { return std::isupper(static_cast<unsigned char>(c)) != 0; }

std::string Lower(std::string_view s) {
  std::string out(s);
  for (char& c : out) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return out;
}

std::string_view TrimSeparators(std::string_view s) {
  while (!s.empty() && (s.front() == '_' || s.front() == ' ' || s.front() == '.'))
    s.remove_prefix(1);
  while (!s.empty() && (s.back() == '_' || s.back() == ' ' || s.back() == '.')) s.remove_suffix(1);
  return s;
}

bool IsLimbBase(const std::string& base);

ParsedName ParseName(std::string_view name) {
  std::string_view s = StripNamespace(name);
  // Rig prefixes that carry no meaning: glTF exports of Mixamo rigs drop the
  // colon ("mixamorigHips"); Reallusion CC3 ("CC_Base_Hip"); 3ds Max biped;
  // VRoid's VRM ("J_Bip_L_UpperLeg"); Blender Rigify's deform bones.
  for (std::string_view prefix : {"mixamorig", "CC_Base_", "Bip001", "Bip01", "J_Bip_", "DEF-"}) {
    if (StartsWith(s, prefix) && s.size() > prefix.size()) {
      s.remove_prefix(prefix.size());
      // "mixamorig1_Hips", "mixamorig2:..." (a second character in one scene).
      if (prefix == "mixamorig") {
        while (s.size() > 1 && std::isdigit(static_cast<unsigned char>(s.front()))) s.remove_prefix(1);
      }
      break;
    }
  }
  s = TrimSeparators(s);
  ParsedName out;
  const std::string lower = Lower(s);
  if (s.size() > 2 && s[0] == 'C' && s[1] == '_') {  // VRoid's centre joints
    s.remove_prefix(2);
  } else if (StartsWith(lower, "left")) {
    out.side = 'L';
    s.remove_prefix(4);
  } else if (StartsWith(lower, "right")) {
    out.side = 'R';
    s.remove_prefix(5);
  } else if (s.size() > 2 && (s[0] == 'L' || s[0] == 'R') && (s[1] == '_' || s[1] == ' ')) {
    out.side = s[0];
    s.remove_prefix(2);
  } else if (s.size() > 2 &&
             (EndsWith(lower, "_l") || EndsWith(lower, ".l") || EndsWith(lower, " l"))) {
    out.side = 'L';
    s.remove_suffix(2);
  } else if (s.size() > 2 &&
             (EndsWith(lower, "_r") || EndsWith(lower, ".r") || EndsWith(lower, " r"))) {
    out.side = 'R';
    s.remove_suffix(2);
  } else if (s.size() > 1 && (s[0] == 'l' || s[0] == 'r' || s[0] == 'L' || s[0] == 'R') &&
             (IsUpper(s[1]) || IsLimbBase(Lower(s.substr(1))))) {
    // DAZ/Poser "lThigh", CMU "LHipJoint", OptiTrack "LUArm", CMU ASF "lfemur".
    out.side = static_cast<char>(std::toupper(static_cast<unsigned char>(s[0])));
    s.remove_prefix(1);
  }
  // Separators inside carry no meaning: Unreal's "spine_01", Blender's
  // "upper_arm", "Neck Twist 01".
  for (char c : Lower(TrimSeparators(s))) {
    if (c != '_' && c != ' ' && c != '.' && c != '-') out.base.push_back(c);
  }
  return out;
}

// Base names per canonical joint, best first. Limb joints take the side from
// the name; centre joints must have none.
const std::vector<std::string_view>& Aliases(int canonical) {
  static const auto* const kAliases = [] {
    auto* a = new std::array<std::vector<std::string_view>, kCanonicalJointCount>();
    (*a)[kHips] = {"hips", "hip", "pelvis"};
    (*a)[kSpine] = {"spine", "spine0", "spine00"};
    (*a)[kSpine1] = {"spine1", "spine01"};
    (*a)[kSpine2] = {"spine2", "spine02", "chest"};
    (*a)[kNeck] = {"neck", "neck0", "neck1", "neck01", "necktwist01"};
    (*a)[kHead] = {"head"};
    for (int side = 0; side < 2; ++side) {
      const int leg = side == 0 ? kLeftUpLeg : kRightUpLeg;
      // CMU ASF femur/tibia/humerus/radius; OptiTrack UArm/FArm.
      (*a)[leg] = {"upleg", "upperleg", "thigh", "femur"};
      (*a)[leg + 1] = {"leg", "lowerleg", "shin", "calf", "knee", "tibia"};
      (*a)[leg + 2] = {"foot", "ankle"};
      (*a)[leg + 3] = {"toebase", "toes", "toe", "ball"};
      const int arm = side == 0 ? kLeftShoulder : kRightShoulder;
      (*a)[arm] = {"shoulder", "collar", "clavicle"};
      (*a)[arm + 1] = {"arm", "upperarm", "shldr", "humerus", "uarm"};
      (*a)[arm + 2] = {"forearm", "lowerarm", "elbow", "radius", "farm"};
      (*a)[arm + 3] = {"hand", "wrist"};
    }
    return a;
  }();
  return (*kAliases)[canonical];
}

// Whether `base` names a limb joint (a sided alias), so that "lfemur" reads
// as a left femur while "lowerback" stays a centre joint.
bool IsLimbBase(const std::string& base) {
  for (int c = kLeftUpLeg; c < kCanonicalJointCount; ++c) {
    if (c >= kRightUpLeg && c <= kRightToeBase) continue;
    if (c >= kRightShoulder) continue;
    for (std::string_view alias : Aliases(c)) {
      if (base == alias) return true;
    }
  }
  return false;
}

char SideOf(int canonical) {
  if ((canonical >= kLeftUpLeg && canonical <= kLeftToeBase) ||
      (canonical >= kLeftShoulder && canonical <= kLeftHand)) {
    return 'L';
  }
  if ((canonical >= kRightUpLeg && canonical <= kRightToeBase) ||
      (canonical >= kRightShoulder && canonical <= kRightHand)) {
    return 'R';
  }
  return 0;
}

// abseil here is built with its own string_view: pass names as std::string.
std::string CName(int canonical) { return std::string(kCanonicalNames[canonical]); }
std::vector<std::string> AllCanonicalNames() {
  return std::vector<std::string>(kCanonicalNames.begin(), kCanonicalNames.end());
}

glm::dvec3 InverseApply(const Transform& t, const glm::dvec3& point) {
  return (glm::inverse(t.rotation) * (point - t.translation)) / t.scale;
}

class Mapper {
 public:
  // `forced` joints (-1: none) are bound first, each by its `forced_rule`.
  Mapper(const Skeleton& skeleton, const std::array<int, kCanonicalJointCount>& forced,
         const std::array<const char*, kCanonicalJointCount>& forced_rule)
      : skeleton_(skeleton), forced_(forced), forced_rule_(forced_rule), rest_(RestWorld(skeleton)) {
    parsed_.reserve(skeleton.joints.size());
    for (const Joint& joint : skeleton.joints) parsed_.push_back(ParseName(joint.name));
  }

  // Per joint, the side its name says ('L', 'R' or 0).
  std::vector<char> NameSides() const {
    std::vector<char> sides;
    for (const ParsedName& parsed : parsed_) sides.push_back(parsed.side);
    return sides;
  }

  absl::StatusOr<JointMap> Run() {
    for (int c = 0; c < kCanonicalJointCount; ++c) {
      if (forced_[c] >= 0) Set(c, forced_[c], forced_rule_[c]);
    }
    if (Bound(kHead) < 0) Set(kHead, Pick(kHead, -1, -1), kByName);
    MapArm(kLeftShoulder);
    MapArm(kRightShoulder);
    MapLeg(kLeftUpLeg);
    MapLeg(kRightUpLeg);
    MapTorso();
    RETURN_IF_ERROR(CheckComplete());
    RETURN_IF_ERROR(CheckStructure());
    AddFoldNotes();
    return map_;
  }

 private:
  static constexpr const char* kByName = "name";
  static constexpr const char* kByHierarchy = "hierarchy";

  int Bound(int c) const { return map_.bindings[c].joint; }
  void Set(int c, int joint, const char* rule) {
    map_.bindings[c].joint = joint;
    map_.bindings[c].local_offset = glm::dvec3(0.0);
    map_.bindings[c].synthesized = false;
    map_.bindings[c].rule = joint >= 0 ? rule : "";
  }
  void Synthesize(int c, int joint, const glm::dvec3& world_point, const std::string& why) {
    map_.bindings[c].joint = joint;
    map_.bindings[c].local_offset = InverseApply(rest_[joint], world_point);
    map_.bindings[c].synthesized = true;
    map_.bindings[c].rule = "synthesized";
    map_.notes.push_back(absl::StrCat("synthesized ", CName(c), " ", why));
  }

  bool IsAncestor(int ancestor, int joint) const {  // strict
    for (int j = skeleton_.joints[joint].parent; j >= 0; j = skeleton_.joints[j].parent) {
      if (j == ancestor) return true;
    }
    return false;
  }

  // The best joint named like canonical `c` that is a strict ancestor of
  // `below` and a strict descendant of `above` (-1: no constraint), or -1.
  int Pick(int c, int below, int above) const {
    const char side = SideOf(c);
    const auto& aliases = Aliases(c);
    for (std::string_view alias : aliases) {
      for (int j = 0; j < skeleton_.size(); ++j) {
        if (parsed_[j].side != side || parsed_[j].base != alias) continue;
        if (below >= 0 && !IsAncestor(j, below)) continue;
        if (above >= 0 && !IsAncestor(above, j)) continue;
        return j;
      }
    }
    return -1;
  }

  // Shoulder, arm, forearm, hand: from the hand up, each must lie above the
  // next. A middle joint no name matches is the parent of the one below it
  // (CMU's LeftShoulder is the upper arm under LeftCollar); a shoulder the
  // file lacks (the arm hangs from the chest) is synthesized at the arm.
  void MapArm(int shoulder) {
    int below = -1;
    for (int c = shoulder + 3; c >= shoulder; --c) {
      if (Bound(c) < 0) Set(c, Pick(c, below, -1), kByName);
      if (Bound(c) < 0 && below >= 0 && c != shoulder) SetParentOf(c, below);
      if (Bound(c) >= 0) below = Bound(c);
    }
    const int arm = Bound(shoulder + 1);
    if (Bound(shoulder) >= 0 || arm < 0) return;
    const int parent = skeleton_.joints[arm].parent;
    if (parent < 0) return;
    if (!IsTrunk(parent)) {
      SetParentOf(shoulder, arm);
    } else {
      Synthesize(shoulder, parent, rest_[arm].translation,
                 absl::StrCat("at '", skeleton_.joints[arm].name, "' (the file has no clavicle)"));
    }
  }

  // The joints where limbs and the spine branch: the head below it, or joints
  // of both sides (a twist bone beside a limb joint leaves it a limb joint).
  bool IsTrunk(int joint) const {
    const int head = Bound(kHead);
    if (head >= 0 && (head == joint || IsAncestor(joint, head))) return true;
    bool left = false;
    bool right = false;
    for (int j = 0; j < skeleton_.size(); ++j) {
      if (j != joint && !IsAncestor(joint, j)) continue;
      left = left || parsed_[j].side == 'L';
      right = right || parsed_[j].side == 'R';
    }
    return left && right;
  }

  // Binds c to the parent of `below` when that parent is a free limb joint.
  void SetParentOf(int c, int below) {
    const int parent = skeleton_.joints[below].parent;
    if (parent < 0 || IsTrunk(parent)) return;
    for (const CanonicalBinding& b : map_.bindings) {
      if (b.joint == parent) return;
    }
    Set(c, parent, "parent of the joint below");
    map_.notes.push_back(absl::StrCat(CName(c), " is '", skeleton_.joints[parent].name,
                                      "', the parent of '", skeleton_.joints[below].name, "'"));
  }

  // Upper leg, leg, foot from the foot up; then the toe below the foot, or one
  // synthesized at the foot's End Site.
  void MapLeg(int upleg) {
    int below = -1;
    for (int c = upleg + 2; c >= upleg; --c) {
      if (Bound(c) < 0) Set(c, Pick(c, below, -1), kByName);
      if (Bound(c) < 0 && below >= 0) SetParentOf(c, below);
      if (Bound(c) >= 0) below = Bound(c);
    }
    const int toe = upleg + 3;
    const int foot = Bound(upleg + 2);
    if (Bound(toe) >= 0 || foot < 0) return;
    Set(toe, Pick(toe, -1, foot), kByName);
    if (Bound(toe) >= 0) return;
    const std::vector<int> children = skeleton_.Children(foot);
    if (skeleton_.joints[foot].end_site) {
      Synthesize(toe, foot, rest_[foot].Apply(*skeleton_.joints[foot].end_site),
                 absl::StrCat("at the End Site of '", skeleton_.joints[foot].name, "'"));
    } else if (children.size() == 1) {
      Set(toe, children[0], kByHierarchy);
      map_.notes.push_back(absl::StrCat(CName(toe), " is '", skeleton_.joints[children[0]].name,
                                        "', the only child of the foot"));
    }
  }

  int CommonAncestor(const std::vector<int>& joints) const {  // inclusive; -1 if none
    for (int j : joints) {
      if (j < 0) return -1;
    }
    if (joints.empty()) return -1;
    for (int a = joints[0]; a >= 0; a = skeleton_.joints[a].parent) {
      bool all = true;
      for (int j : joints) all = all && (j == a || IsAncestor(a, j));
      if (all) return a;
    }
    return -1;
  }

  // Joints strictly between `from` and `to` (an ancestor of `to`), top down.
  std::vector<int> Between(int from, int to) const {
    std::vector<int> path;
    for (int j = skeleton_.joints[to].parent; j >= 0 && j != from; j = skeleton_.joints[j].parent) {
      path.push_back(j);
    }
    std::reverse(path.begin(), path.end());
    return path;
  }

  // Chest (Spine2) = the joint parenting head and shoulders; Hips = the joint
  // parenting legs and chest; Spine/Spine1 from the chain between; Neck on the
  // way from the chest to the head.
  void MapTorso() {
    if (Bound(kSpine2) < 0) {
      const int chest = CommonAncestor({Bound(kHead), Bound(kLeftShoulder), Bound(kRightShoulder)});
      if (chest >= 0 && chest != Bound(kHead) && chest != Bound(kLeftShoulder) &&
          chest != Bound(kRightShoulder)) {
        Set(kSpine2, chest, kByHierarchy);
      }
    }
    const int chest = Bound(kSpine2);
    if (Bound(kHips) < 0) {
      const int hips = CommonAncestor({Bound(kLeftUpLeg), Bound(kRightUpLeg), chest});
      if (hips >= 0 && hips != chest && hips != Bound(kLeftUpLeg) && hips != Bound(kRightUpLeg)) {
        Set(kHips, hips, kByHierarchy);
      }
    }
    const int hips = Bound(kHips);
    if (chest >= 0 && hips >= 0 && IsAncestor(hips, chest) &&
        (Bound(kSpine) < 0 || Bound(kSpine1) < 0)) {
      MapSpine(hips, chest);
    }
    const int head = Bound(kHead);
    if (Bound(kNeck) < 0 && chest >= 0 && head >= 0 && IsAncestor(chest, head)) {
      const std::vector<int> path = Between(chest, head);
      int neck = -1;
      for (std::string_view alias : Aliases(kNeck)) {
        for (int j : path) {
          if (neck < 0 && parsed_[j].side == 0 && parsed_[j].base == alias) neck = j;
        }
      }
      const char* rule = neck >= 0 ? kByName : kByHierarchy;
      if (neck < 0 && !path.empty()) neck = path.front();
      if (neck >= 0) {
        Set(kNeck, neck, rule);
      } else {
        Synthesize(kNeck, chest, 0.5 * (rest_[chest].translation + rest_[head].translation),
                   "half way between the chest and the head");
      }
    }
  }

  void MapSpine(int hips, int chest) {
    std::vector<int> chain = Between(hips, chest);
    chain.push_back(chest);  // chain.back() is Spine2
    const int n = static_cast<int>(chain.size());
    int spine = -1;
    int spine1 = -1;
    if (n == 3) {
      spine = chain[0];
      spine1 = chain[1];
    } else if (n > 3) {
      auto by_name = [&](int c, int from) {
        for (std::string_view alias : Aliases(c)) {
          for (int i = from; i < n - 1; ++i) {
            if (parsed_[chain[i]].side == 0 && parsed_[chain[i]].base == alias) return i;
          }
        }
        return -1;
      };
      int i0 = by_name(kSpine, 0);
      int i1 = i0 >= 0 ? by_name(kSpine1, i0 + 1) : -1;
      if (i0 < 0 || i1 < 0) {  // spread evenly
        i0 = 0;
        i1 = (n - 1) / 2;
        map_.notes.push_back(
            absl::StrFormat("spine chain has %d joints; spread Spine, Spine1, Spine2 over it", n));
      }
      spine = chain[i0];
      spine1 = chain[i1];
    }
    if (spine >= 0) {
      if (Bound(kSpine) < 0) Set(kSpine, spine, kByHierarchy);
      if (Bound(kSpine1) < 0) Set(kSpine1, spine1, kByHierarchy);
      return;
    }
    if (n == 2) {
      if (Bound(kSpine) < 0) Set(kSpine, chain[0], kByHierarchy);
      if (Bound(kSpine1) < 0) {
        Synthesize(
            kSpine1, chain[0], 0.5 * (rest_[chain[0]].translation + rest_[chain[1]].translation),
            absl::StrCat("half way between '", skeleton_.joints[chain[0]].name, "' and '",
                         skeleton_.joints[chain[1]].name, "' (the file has two spine joints)"));
      }
    } else if (n == 1) {
      const glm::dvec3 a = rest_[hips].translation;
      const glm::dvec3 b = rest_[chest].translation;
      if (Bound(kSpine) < 0) {
        Synthesize(kSpine, hips, a + (b - a) / 3.0,
                   "a third of the way from the hips to the chest (the file has one spine joint)");
      }
      if (Bound(kSpine1) < 0) {
        Synthesize(kSpine1, hips, a + (b - a) * (2.0 / 3.0),
                   "two thirds of the way from the hips to the chest");
      }
    }
  }

  absl::Status CheckComplete() const {
    std::vector<std::string> missing;
    for (int c = 0; c < kCanonicalJointCount; ++c) {
      if (Bound(c) < 0) missing.emplace_back(CName(c));
    }
    if (missing.empty()) return absl::OkStatus();
    std::string example;
    for (size_t i = 0; i < missing.size() && i < 2; ++i) {
      absl::StrAppend(&example, i ? ", " : "", "\"", missing[i],
                      "\": \"<joint name in the file>\"");
    }
    return absl::InvalidArgumentError(absl::StrCat(
        "cannot map the skeleton (", skeleton_.size(), " joints",
        missing.size() * 2 > kCanonicalJointCount ? "; it does not look like a humanoid" : "",
        ") onto the 22 canonical humanoid joints: missing ", absl::StrJoin(missing, ", "),
        ". Supply a joint map with --joint-map FILE.json, a JSON object from canonical joint to "
        "joint name, e.g. {",
        example, "}; joints it does not name are mapped automatically"));
  }

  absl::Status CheckStructure() const {
    std::set<int> used;
    for (int c = 0; c < kCanonicalJointCount; ++c) {
      const CanonicalBinding& b = map_.bindings[c];
      if (b.synthesized) continue;
      for (int other = 0; other < c; ++other) {
        if (!map_.bindings[other].synthesized && map_.bindings[other].joint == b.joint) {
          return absl::InvalidArgumentError(absl::StrFormat(
              "canonical joints %s and %s are both mapped to joint '%s'; each needs its own "
              "joint (fix the --joint-map file)",
              CName(other), CName(c), skeleton_.joints[b.joint].name));
        }
      }
    }
    // Every canonical joint must lie below its canonical parent (a bound joint
    // equal to the parent's is allowed only for synthesized joints).
    for (int c = 1; c < kCanonicalJointCount; ++c) {
      const int parent = map_.bindings[kCanonicalParents[c]].joint;
      const int joint = map_.bindings[c].joint;
      const bool ok = joint == parent ? (map_.bindings[c].synthesized ||
                                         map_.bindings[kCanonicalParents[c]].synthesized)
                                      : IsAncestor(parent, joint);
      if (!ok) {
        return absl::InvalidArgumentError(absl::StrFormat(
            "joint '%s' (mapped to %s) does not descend from '%s' (mapped to %s); the skeleton's "
            "hierarchy does not match a humanoid's, or the --joint-map file maps the wrong joint",
            skeleton_.joints[joint].name, CName(c), skeleton_.joints[parent].name,
            CName(kCanonicalParents[c])));
      }
    }
    return absl::OkStatus();
  }

  void AddFoldNotes() {
    std::set<int> noted;
    for (int c = 1; c < kCanonicalJointCount; ++c) {
      const int parent = map_.bindings[kCanonicalParents[c]].joint;
      const int joint = map_.bindings[c].joint;
      if (joint == parent || !IsAncestor(parent, joint)) continue;
      for (int j : Between(parent, joint)) {
        bool canonical = false;
        for (const CanonicalBinding& b : map_.bindings) canonical = canonical || b.joint == j;
        if (canonical || !noted.insert(j).second) continue;
        map_.notes.push_back(absl::StrCat("folded '", skeleton_.joints[j].name, "' into the ",
                                          CName(kCanonicalParents[c]), "-", CName(c), " bone"));
      }
    }
    for (int j = skeleton_.joints[Bound(kHips)].parent; j >= 0; j = skeleton_.joints[j].parent) {
      map_.notes.push_back(
          absl::StrCat("'", skeleton_.joints[j].name, "' above Hips is not a canonical joint"));
    }
  }

  const Skeleton& skeleton_;
  const std::array<int, kCanonicalJointCount>& forced_;
  const std::array<const char*, kCanonicalJointCount>& forced_rule_;
  const std::vector<Transform> rest_;
  std::vector<ParsedName> parsed_;
  JointMap map_;
};

}  // namespace

absl::StatusOr<JointMap> MapToCanonical(const Skeleton& skeleton) {
  return MapToCanonical(skeleton, UserJointMap{});
}

absl::StatusOr<JointMap> MapToCanonical(const Skeleton& skeleton, const UserJointMap& user_map) {
  return MapToCanonical(skeleton, user_map, nullptr);
}

absl::StatusOr<JointMap> MapToCanonical(const Skeleton& skeleton, const UserJointMap& user_map,
                                        const Motion* motion) {
  RETURN_IF_ERROR(skeleton.Validate());
  std::array<int, kCanonicalJointCount> forced;
  forced.fill(-1);
  for (const auto& [canonical, name] : user_map) {
    const int c = CanonicalIndex(canonical);
    if (c < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("joint map names '", canonical,
                       "', which is not a canonical joint; the canonical joints are ",
                       absl::StrJoin(AllCanonicalNames(), ", ")));
    }
    int joint = skeleton.Find(name);
    if (joint < 0) {  // accept the name without its namespace when unique
      for (int j = 0; j < skeleton.size(); ++j) {
        if (StripNamespace(skeleton.joints[j].name) != name) continue;
        if (joint >= 0) {
          return absl::InvalidArgumentError(absl::StrCat(
              "joint map entry \"", canonical, "\": \"", name,
              "\" matches several joints of the skeleton; give the full name with its prefix"));
        }
        joint = j;
      }
    }
    if (joint < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("joint map entry \"", canonical, "\": \"", name, "\" names no joint of the ",
                       skeleton.size(), "-joint skeleton (names are case-sensitive)"));
    }
    forced[c] = joint;
  }
  std::array<const char*, kCanonicalJointCount> forced_rule;
  forced_rule.fill("user map");
  Mapper by_name(skeleton, forced, forced_rule);
  absl::StatusOr<JointMap> named = by_name.Run();
  if (!named.ok()) {
    // Names no rule knows: the shape of the hierarchy binds what the user's
    // map does not, and the name and hierarchy rules do the rest.
    absl::StatusOr<TopologyBindings> shape = BindByTopology(skeleton, by_name.NameSides(), motion);
    if (!shape.ok()) {
      return absl::Status(named.status().code(),
                          absl::StrCat(named.status().message(),
                                       ". Nor does its shape map: ", shape.status().message()));
    }
    for (int c = 0; c < kCanonicalJointCount; ++c) {
      if (forced[c] < 0 && shape->joints[c] >= 0) {
        forced[c] = shape->joints[c];
        forced_rule[c] = "shape";
      }
    }
    Mapper by_shape(skeleton, forced, forced_rule);
    absl::StatusOr<JointMap> shaped = by_shape.Run();
    if (!shaped.ok()) {
      return absl::Status(named.status().code(),
                          absl::StrCat(named.status().message(), ". Its shape maps the main joints (",
                                       shape->notes.front(), ") but not the rest: ",
                                       shaped.status().message()));
    }
    shaped->notes.insert(shaped->notes.begin(), shape->notes.begin(), shape->notes.end());
    named = std::move(shaped);
  }
  JointMap map = *std::move(named);
  if (!user_map.empty()) {
    map.notes.insert(map.notes.begin(),
                     absl::StrFormat("%d joints given by the user joint map", user_map.size()));
  }
  return map;
}

absl::StatusOr<UserJointMap> ReadUserJointMap(const std::string& path) {
  std::ifstream in(path);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot open joint map file '", path, "'"));
  std::stringstream text;
  text << in.rdbuf();
  const nlohmann::json json =
      nlohmann::json::parse(text.str(), nullptr, /*allow_exceptions=*/false);
  if (json.is_discarded()) {
    return absl::InvalidArgumentError(absl::StrCat(
        "joint map file '", path,
        "' is not valid JSON; expected an object like {\"Hips\": \"mixamorig:Hips\", ...}"));
  }
  if (!json.is_object()) {
    return absl::InvalidArgumentError(
        absl::StrCat("joint map file '", path, "' holds JSON ", json.type_name(),
                     ", not an object; expected {\"Hips\": \"mixamorig:Hips\", ...}"));
  }
  UserJointMap out;
  for (const auto& [key, value] : json.items()) {
    if (!value.is_string()) {
      return absl::InvalidArgumentError(absl::StrCat("joint map file '", path, "': the value of \"",
                                                     key, "\" is ", value.type_name(),
                                                     ", not a string (a joint name in the file)"));
    }
    out[key] = value.get<std::string>();
  }
  return out;
}

std::vector<Transform> CanonicalWorldTransforms(const Skeleton& skeleton, const JointMap& map,
                                                const Motion& motion) {
  std::vector<Transform> out(static_cast<size_t>(motion.frame_count()) * kCanonicalJointCount);
  std::vector<Transform> world;
  for (int f = 0; f < motion.frame_count(); ++f) {
    FrameWorld(skeleton, motion, f, &world);
    CanonicalFromWorld(map, world, &out[static_cast<size_t>(f) * kCanonicalJointCount]);
  }
  return out;
}

void CanonicalFromWorld(const JointMap& map, const std::vector<Transform>& world, Transform* out) {
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    const CanonicalBinding& b = map.bindings[c];
    out[c] = world[b.joint];
    out[c].translation = world[b.joint].Apply(b.local_offset);
  }
}

std::array<Transform, kCanonicalJointCount> CanonicalRestTransforms(const Skeleton& skeleton,
                                                                    const JointMap& map) {
  const std::vector<Transform> world = RestWorld(skeleton);
  std::array<Transform, kCanonicalJointCount> out;
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    const CanonicalBinding& b = map.bindings[c];
    out[c] = world[b.joint];
    out[c].translation = world[b.joint].Apply(b.local_offset);
  }
  return out;
}

absl::Status ValidateJointMap(const Skeleton& skeleton, const JointMap& map, const char* which) {
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    const int joint = map.bindings[c].joint;
    if (joint < 0 || joint >= skeleton.size()) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s joint map binds %s to joint %d, but the %s skeleton has %d joints; map the skeleton "
          "with MapToCanonical first",
          which, std::string(kCanonicalNames[c]), joint, which, skeleton.size()));
    }
  }
  return absl::OkStatus();
}

}  // namespace retarget
