#include "model/core/humanoid_topology.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <optional>

#include <glm/geometric.hpp>

#include "absl/strings/str_cat.h"
#include "model/core/forward_kinematics.h"
#include "model/core/status_macros.h"

namespace retarget {
namespace {

// Mirrored limbs: lengths within this ratio (real rigs are symmetric to a few
// per cent; a 25 % margin still tells an arm from a leg or a finger).
constexpr double kMirrorRatio = 1.25;
// The legs hang away from the spine: the angle between the hips-to-chest line
// and each hip-to-ankle line is over 105 degrees (standing near 180, a
// sprinter's trailing leg under a leaning trunk about 120, a quadruped's
// level spine 90).
constexpr double kLegsAgainstSpineCos = -0.25;
// Frames of a motion tried when the rest pose shows no humanoid.
constexpr int kFramesTried = 8;
// A humanoid's joints have a few children (a hand has five fingers); of a
// joint with hundreds of limb-like children (props, cloth) only the longest
// this many are paired, so the search stays small.
constexpr size_t kMaxLimbsPerJoint = 16;

// A limb chain from one child of a branching joint: the joints along the
// longest path down, and where on it the limb's joints are.
struct Limb {
  std::vector<int> chain;
  // Indices into `chain`: thigh, shin, foot (upper arm, forearm, hand).
  std::array<int, 3> at{-1, -1, -1};
  int before = -1;  // the clavicle of an arm, or -1
  int after = -1;   // the toe of a leg, or -1
  double length = 0.0;  // of the two long bones
};

struct LimbPair {
  Limb a;
  Limb b;
};

// One way to read the skeleton as a humanoid; the one with the longest limbs wins.
struct Candidate {
  int hips = -1;
  int chest = -1;
  int head = -1;
  LimbPair legs;
  LimbPair arms;
  double score = 0.0;
};

class TopologySearch {
 public:
  TopologySearch(const Skeleton& skeleton, const std::vector<char>& name_sides, const Motion* motion)
      : skeleton_(skeleton), sides_(name_sides), motion_(motion), rest_(RestWorld(skeleton)) {
    const int n = skeleton.size();
    children_.resize(n);
    height_.assign(n, 0);
    subtree_.assign(n, 1);
    for (int j = 0; j < n; ++j) {
      if (skeleton.joints[j].parent >= 0) children_[skeleton.joints[j].parent].push_back(j);
    }
    for (int j = n - 1; j >= 0; --j) {  // parents precede children
      const int p = skeleton.joints[j].parent;
      if (p >= 0) height_[p] = std::max(height_[p], height_[j] + 1);
      if (p >= 0) subtree_[p] += subtree_[j];
    }
    leg_pairs_.resize(n);
    arm_pairs_.resize(n);
    for (int j = 0; j < n; ++j) {
      leg_pairs_[j] = MirroredPairs(j, &TopologySearch::LegFrom, /*same_layout=*/true);
      arm_pairs_[j] = MirroredPairs(j, &TopologySearch::ArmFrom, /*same_layout=*/false);
    }
  }

  absl::StatusOr<TopologyBindings> Run() {
    // Legs hang from one joint and the arms from another; the hips are where
    // the legs' joint and the chest's branch apart (a pelvis joint between the
    // hips and the legs folds into the hips).
    std::optional<Candidate> best;
    for (int legs_root = 0; legs_root < skeleton_.size(); ++legs_root) {
      for (const LimbPair& legs : leg_pairs_[legs_root]) {
        for (int chest = 0; chest < skeleton_.size(); ++chest) {
          if (chest == legs_root || arm_pairs_[chest].empty() || IsAncestor(chest, legs_root) ||
              IsAncestor(legs.a.chain[0], chest) || IsAncestor(legs.b.chain[0], chest)) {
            continue;
          }
          const int hips = CommonAncestor(legs_root, chest);
          if (hips < 0 || hips == chest) continue;
          ConsiderChest(hips, legs, chest, &best);
        }
      }
    }
    if (!best) {
      return absl::FailedPreconditionError(
          "its hierarchy has no two mirrored leg chains below a spine to a joint with two "
          "mirrored arm chains and a head");
    }
    return Bind(*best);
  }

 private:

  // Bone lengths are the same in every pose: read in the rest pose.
  double Bone(int from, int to) const {
    return glm::length(rest_[to].translation - rest_[from].translation);
  }

  bool IsAncestor(int ancestor, int joint) const {  // inclusive
    for (int j = joint; j >= 0; j = skeleton_.joints[j].parent) {
      if (j == ancestor) return true;
    }
    return false;
  }
  int CommonAncestor(int a, int b) const {  // inclusive; -1 in a forest
    for (int j = a; j >= 0; j = skeleton_.joints[j].parent) {
      if (IsAncestor(j, b)) return j;
    }
    return -1;
  }

  // The longest path down from `root`; ties go to the longer bone.
  std::vector<int> ChainFrom(int root) const {
    std::vector<int> chain = {root};
    for (int j = root; !children_[j].empty();) {
      int next = children_[j][0];
      for (int c : children_[j]) {
        if (height_[c] > height_[next] || (height_[c] == height_[next] && Bone(j, c) > Bone(j, next)))
          next = c;
      }
      chain.push_back(next);
      j = next;
    }
    return chain;
  }

  // A leg: its two longest consecutive bones are the thigh and the shin (a
  // hip joint above them and the toes below are shorter).
  std::optional<Limb> LegFrom(int root) const {
    Limb limb;
    limb.chain = ChainFrom(root);
    const int n = static_cast<int>(limb.chain.size());
    for (int i = 0; i + 2 < n; ++i) {
      const double pair = Bone(limb.chain[i], limb.chain[i + 1]) +
                          Bone(limb.chain[i + 1], limb.chain[i + 2]);
      if (pair > limb.length) {
        limb.length = pair;
        limb.at = {i, i + 1, i + 2};
      }
    }
    if (limb.at[0] < 0 || !(limb.length > 0.0)) return std::nullopt;
    limb.before = limb.at[0] - 1;
    limb.after = limb.at[2] + 1 < n ? limb.at[2] + 1 : -1;
    return limb;
  }

  // An arm: the hand is where the fingers branch (the deepest branching on
  // the chain; twist bones branch higher up), else where the two longest
  // consecutive bones end; the
  // forearm, upper arm and clavicle are the points before it. Joints at one
  // point (a clavicle root on the chest) count as the topmost of them, but
  // for the hand (CMU's lhand under LeftWrist at its point).
  std::optional<Limb> ArmFrom(int root) const {
    Limb limb;
    limb.chain = ChainFrom(root);
    const int n = static_cast<int>(limb.chain.size());
    double total = 0.0;
    for (int k = 1; k < n; ++k) total += Bone(limb.chain[k - 1], limb.chain[k]);
    if (!(total > 0.0)) return std::nullopt;
    const double same_point = 0.01 * total;
    const auto top = [&](int k) {
      while (k > 0 && Bone(limb.chain[k - 1], limb.chain[k]) <= same_point) --k;
      return k;
    };
    int hand = -1;
    for (int k = n - 1; k >= 2 && hand < 0; --k) {
      if (children_[limb.chain[k]].size() >= 2) hand = k;
    }
    if (hand < 0) {  // no fingers: the two longest consecutive bones end at the hand
      const std::optional<Limb> like_a_leg = LegFrom(root);
      if (!like_a_leg) return std::nullopt;
      hand = like_a_leg->at[2];
    }
    // The hand is the joint the fingers hang from; the forearm ends at its point.
    const int wrist = top(hand);
    const int forearm = wrist > 0 ? top(wrist - 1) : -1;
    const int arm = forearm > 0 ? top(forearm - 1) : -1;
    if (arm < 0) return std::nullopt;
    limb.at = {arm, forearm, hand};
    limb.before = arm > 0 ? top(arm - 1) : -1;
    limb.length = Bone(limb.chain[arm], limb.chain[forearm]) +
                  Bone(limb.chain[forearm], limb.chain[wrist]);
    return limb;
  }

  // Pairs of `joint`'s children whose limbs (by `limb_from`) mirror each
  // other: lengths within kMirrorRatio and, with `same_layout`, their joints
  // at the same places along the chains.
  std::vector<LimbPair> MirroredPairs(int joint,
                                      std::optional<Limb> (TopologySearch::*limb_from)(int) const,
                                      bool same_layout) const {
    std::vector<LimbPair> pairs;
    const std::vector<int>& kids = children_[joint];
    if (kids.size() < 2) return pairs;
    std::vector<Limb> limbs;
    for (int c : kids) {
      if (std::optional<Limb> limb = (this->*limb_from)(c)) limbs.push_back(*std::move(limb));
    }
    std::stable_sort(limbs.begin(), limbs.end(),
                     [](const Limb& x, const Limb& y) { return x.length > y.length; });
    if (limbs.size() > kMaxLimbsPerJoint) limbs.resize(kMaxLimbsPerJoint);
    for (size_t i = 0; i < limbs.size(); ++i) {
      for (size_t k = i + 1; k < limbs.size(); ++k) {
        const Limb& a = limbs[i];
        const Limb& b = limbs[k];
        const double ratio = a.length / b.length;
        // Mirrored limbs hold about as many joints (a neck and head beside an
        // arm with its fingers do not).
        const int joints_a = subtree_[a.chain[0]];
        const int joints_b = subtree_[b.chain[0]];
        if ((same_layout && a.at != b.at) || ratio > kMirrorRatio || ratio < 1.0 / kMirrorRatio ||
            joints_a > 2 * joints_b || joints_b > 2 * joints_a) {
          continue;
        }
        pairs.push_back({a, b});
      }
    }
    return pairs;
  }

  // The head: the first joint of the head chain that branches (jaw, eyes),
  // else its last point, or the one before a leaf that only marks the top (a
  // HeadTop_End after a neck and a head: no End Site, or one of length 0).
  int HeadOf(int head_root) const {
    const std::vector<int> chain = ChainFrom(head_root);
    double total = 0.0;
    for (int j : chain) total += Bone(skeleton_.joints[j].parent, j);
    for (size_t k = 0; k < chain.size(); ++k) {
      if (children_[chain[k]].size() < 2) continue;
      // The topmost joint at the branching point (CC3's FacialBone sits on its head).
      while (k > 0 && Bone(chain[k - 1], chain[k]) <= 0.01 * total) --k;
      return chain[k];
    }
    std::vector<int> points;  // the joints that start a new point
    for (int j : chain) {
      if (Bone(skeleton_.joints[j].parent, j) > 0.01 * total) points.push_back(j);
    }
    if (points.empty()) return chain.back();
    const retarget::Joint& last = skeleton_.joints[chain.back()];
    const bool marks_top = !last.end_site || !(glm::length(*last.end_site) > 0.0);
    if (points.size() >= 3 && points.back() == chain.back() && marks_top) {
      return points[points.size() - 2];
    }
    return points.back();
  }

  void ConsiderChest(int hips, const LimbPair& legs, int chest,
                     std::optional<Candidate>* best) const {
    for (const LimbPair& arms : arm_pairs_[chest]) {
      // The head chain: the longest branch of the chest that is not an arm.
      int head_root = -1;
      double head_length = -1.0;
      for (int c : children_[chest]) {
        if (c == arms.a.chain[0] || c == arms.b.chain[0]) continue;
        const double length = Bone(chest, ChainFrom(c).back());
        if (length > head_length) {
          head_length = length;
          head_root = c;
        }
      }
      if (head_root < 0) continue;
      const double score = legs.a.length + legs.b.length + arms.a.length + arms.b.length;
      if (*best && (*best)->score >= score) continue;
      *best = Candidate{hips, chest, HeadOf(head_root), legs, arms, score};
    }
  }

  static int Joint(const Limb& limb, int k) { return limb.chain[limb.at[k]]; }

  // Where a foot points in `pose`: to its toe joint or End Site, or nothing.
  std::optional<glm::dvec3> ToeDirection(const Limb& leg, const std::vector<Transform>& pose) const {
    const int foot = Joint(leg, 2);
    if (leg.after >= 0) return pose[leg.chain[leg.after]].translation - pose[foot].translation;
    if (skeleton_.joints[foot].end_site) {
      return pose[foot].Apply(*skeleton_.joints[foot].end_site) - pose[foot].translation;
    }
    return std::nullopt;
  }

  int NameSide(const Limb& limb) const {  // +1 left, -1 right, 0 unknown
    int votes = 0;
    for (int j : limb.chain) votes += sides_[j] == 'L' ? 1 : (sides_[j] == 'R' ? -1 : 0);
    return votes > 0 ? 1 : (votes < 0 ? -1 : 0);
  }

  // Which of each mirrored pair is the left one.
  struct Sides {
    bool a_is_left_leg = false;
    bool a_is_left_arm = false;
  };

  // OK when `pose` (world transforms of every joint) shows `c` as a humanoid:
  // each leg pointing away from the spine (else FailedPrecondition), the hands
  // well above the feet (else OutOfRange: a quadruped's).
  absl::Status CheckHumanoid(const Candidate& c, const std::vector<Transform>& pose,
                             const std::string& pose_name) const {
    const auto position = [&pose](int joint) { return pose[joint].translation; };
    const glm::dvec3 spine = position(c.chest) - position(c.hips);
    const glm::dvec3 leg_a = position(Joint(c.legs.a, 2)) - position(Joint(c.legs.a, 0));
    const glm::dvec3 leg_b = position(Joint(c.legs.b, 2)) - position(Joint(c.legs.b, 0));
    const double spine_length = glm::length(spine);
    const auto against_spine = [&](const glm::dvec3& leg) {
      const double length = glm::length(leg);
      return length > 0.0 && glm::dot(spine, leg) / (spine_length * length) <= kLegsAgainstSpineCos;
    };
    // Each leg on its own: two legs spread along a line (bones along X) sum
    // to nothing and would point anywhere.
    if (!(spine_length > 0.0) || !against_spine(leg_a) || !against_spine(leg_b)) {
      return absl::FailedPreconditionError(absl::StrCat(
          "in its ", pose_name, " the legs from '", skeleton_.joints[c.hips].name,
          "' do not point away from the spine to '", skeleton_.joints[c.chest].name,
          "' (a humanoid's do; a quadruped's spine is level)"));
    }
    // A quadruped's forelegs reach the floor as its hind legs do; a humanoid's
    // hands are well above its feet in any rest pose (at the shoulders in a
    // T-pose, beside the hips with the arms hanging): over 0.3 leg lengths.
    const double mean_leg = (glm::length(leg_a) + glm::length(leg_b)) / 2.0;
    const glm::dvec3 down = glm::normalize(leg_a + leg_b);
    const double hands_above_feet =
        glm::dot(position(Joint(c.legs.a, 2)) + position(Joint(c.legs.b, 2)) -
                     position(Joint(c.arms.a, 2)) - position(Joint(c.arms.b, 2)),
                 down) / 2.0;
    if (!(hands_above_feet > 0.3 * mean_leg)) {
      return absl::OutOfRangeError(absl::StrCat(
          "in its ", pose_name, " the hands of '", skeleton_.joints[c.chest].name,
          "' are as low as the feet (a quadruped's forelegs; a humanoid's hands are well above "
          "its feet)"));
    }
    return absl::OkStatus();
  }

  // Left and right from the facing in `pose`: up along the spine, forward
  // along the feet and the knees' bend, left = up x forward.
  absl::StatusOr<Sides> FacingSides(const Candidate& c, const std::vector<Transform>& pose,
                                    const std::string& pose_name) const {
    const auto position = [&pose](int joint) { return pose[joint].translation; };
    const glm::dvec3 up = glm::normalize(position(c.chest) - position(c.hips));
    // Feet point forward and down (an ankle-to-toe line standing is 40-50
    // degrees off the floor); one along the spine (within 25 degrees: a rest
    // pose of bones along X, a foot pointed in a step) says nothing.
    // Knees bend forward: a bent knee lies in front of its hip-to-ankle line
    // (a running stride's trailing foot can point back; its knee does not).
    glm::dvec3 forward(0.0);
    for (const Limb* leg : {&c.legs.a, &c.legs.b}) {
      const std::optional<glm::dvec3> toe = ToeDirection(*leg, pose);
      if (toe && std::abs(glm::dot(glm::normalize(*toe), up)) <= 0.9) forward += *toe;
      const glm::dvec3 hip = position(Joint(*leg, 0));
      const glm::dvec3 hip_to_ankle = position(Joint(*leg, 2)) - hip;
      const glm::dvec3 hip_to_knee = position(Joint(*leg, 1)) - hip;
      if (glm::length(hip_to_ankle) > 0.0) {
        const glm::dvec3 line = glm::normalize(hip_to_ankle);
        forward += hip_to_knee - glm::dot(hip_to_knee, line) * line;
      }
    }
    forward -= glm::dot(forward, up) * up;
    const glm::dvec3 left = glm::cross(up, forward);
    const glm::dvec3 hips_across = position(Joint(c.legs.a, 0)) - position(Joint(c.legs.b, 0));
    const glm::dvec3 arms_across = position(Joint(c.arms.a, 0)) - position(Joint(c.arms.b, 0));
    // Degenerate when the feet point along the spine or the limbs start at
    // one point: a tenth of the limbs' spacing is well above rounding.
    const double scale =
        glm::length(left) * std::min(glm::length(hips_across), glm::length(arms_across));
    if (!(std::abs(glm::dot(left, hips_across)) > 0.1 * scale) ||
        !(std::abs(glm::dot(left, arms_across)) > 0.1 * scale)) {
      return absl::FailedPreconditionError(absl::StrCat(
          "its names do not say left from right and its ", pose_name, " does not either (the "
          "feet of '", skeleton_.joints[c.hips].name, "' do not point forward across the hips)"));
    }
    return Sides{glm::dot(left, hips_across) > 0.0, glm::dot(left, arms_across) > 0.0};
  }

  // The poses the shape is read in: the rest pose, else up to kFramesTried
  // frames spread over the motion (one of them shows the performer standing
  // with a foot forward). Sides from names when they tell them apart, else
  // from the facing: the rest pose's, or the majority of the frames'.
  absl::StatusOr<TopologyBindings> Bind(const Candidate& c) const {
    const bool named = NameSide(c.legs.a) != 0 && NameSide(c.legs.a) == -NameSide(c.legs.b) &&
                       NameSide(c.arms.a) != 0 && NameSide(c.arms.a) == -NameSide(c.arms.b);
    const Sides by_name{NameSide(c.legs.a) > 0, NameSide(c.arms.a) > 0};
    absl::Status rest_check = CheckHumanoid(c, rest_, "rest pose");
    // A rest pose whose legs hang from the spine but whose hands are as low as
    // the feet is a quadruped's: no frame (a leap) makes it a humanoid.
    if (absl::IsOutOfRange(rest_check)) return absl::FailedPreconditionError(rest_check.message());
    if (rest_check.ok()) {
      if (named) return Build(c, by_name, "left and right as the names say");
      absl::StatusOr<Sides> sides = FacingSides(c, rest_, "rest pose");
      if (sides.ok()) {
        return Build(c, *sides, "left and right from the facing in the rest pose (up along the "
                                "spine, forward along the feet and knees)");
      }
      rest_check = sides.status();
    }
    std::string why(rest_check.message());
    const int frames = motion_ == nullptr ? 0 : motion_->frame_count();
    const int tries = std::min(frames, kFramesTried);
    int humanoid_frames = 0;
    int leg_votes = 0;  // + for a_is_left_leg
    int arm_votes = 0;
    std::vector<Transform> world;
    for (int t = 0; t < tries; ++t) {
      const int f = static_cast<int>(static_cast<long long>(t) * frames / tries);
      FrameWorld(skeleton_, *motion_, f, &world);
      const std::string pose_name = absl::StrCat("frame ", f);
      absl::Status check = CheckHumanoid(c, world, pose_name);
      absl::StatusOr<Sides> sides = check.ok() ? FacingSides(c, world, pose_name) : check;
      if (check.ok()) ++humanoid_frames;
      if (sides.ok()) {
        leg_votes += sides->a_is_left_leg ? 1 : -1;
        arm_votes += sides->a_is_left_arm ? 1 : -1;
      } else if (t == 0) {
        absl::StrAppend(&why, "; ", sides.status().message());
      }
    }
    // A capture stands in most of its frames; a few that pass (a leap) do not
    // make a body a humanoid.
    if (2 * humanoid_frames < tries) {
      if (tries > 1) absl::StrAppend(&why, " (nor in most of ", tries, " frames of the motion)");
      return absl::FailedPreconditionError(why);
    }
    if (named) return Build(c, by_name, "left and right as the names say");
    if (leg_votes != 0 && arm_votes != 0) {
      return Build(c, Sides{leg_votes > 0, arm_votes > 0},
                   absl::StrCat("left and right from the facing in ", tries,
                                " frames of the motion (up along the spine, forward along the "
                                "feet and knees; the majority of the frames that show it)"));
    }
    if (tries > 1) absl::StrAppend(&why, " (nor in ", tries - 1, " later frames)");
    return absl::FailedPreconditionError(why);
  }

  TopologyBindings Build(const Candidate& c, const Sides& sides, const std::string& how_sides) const {
    TopologyBindings out;
    out.joints.fill(-1);
    const Limb& left_leg = sides.a_is_left_leg ? c.legs.a : c.legs.b;
    const Limb& right_leg = sides.a_is_left_leg ? c.legs.b : c.legs.a;
    const Limb& left_arm = sides.a_is_left_arm ? c.arms.a : c.arms.b;
    const Limb& right_arm = sides.a_is_left_arm ? c.arms.b : c.arms.a;
    out.joints[kHips] = c.hips;
    out.joints[kSpine2] = c.chest;
    out.joints[kHead] = c.head;
    for (const auto& [leg, upleg] : {std::pair{&left_leg, kLeftUpLeg}, {&right_leg, kRightUpLeg}}) {
      for (int k = 0; k < 3; ++k) out.joints[upleg + k] = Joint(*leg, k);
      if (leg->after >= 0) out.joints[upleg + 3] = leg->chain[leg->after];
    }
    for (const auto& [arm, shoulder] :
         {std::pair{&left_arm, kLeftShoulder}, {&right_arm, kRightShoulder}}) {
      for (int k = 0; k < 3; ++k) out.joints[shoulder + 1 + k] = Joint(*arm, k);
      if (arm->before >= 0) out.joints[shoulder] = arm->chain[arm->before];
    }
    out.notes.push_back(absl::StrCat(
        "no naming rule maps this skeleton; mapped by its shape: hips '",
        skeleton_.joints[c.hips].name, "' (two mirrored leg chains and the spine), chest '",
        skeleton_.joints[c.chest].name, "' (two mirrored arm chains and the head), head '",
        skeleton_.joints[c.head].name, "'; thigh and shin are the legs' two longest bones, the "
        "hands where the fingers branch; ", how_sides));
    return out;
  }

  const Skeleton& skeleton_;
  const std::vector<char>& sides_;
  const Motion* motion_;
  const std::vector<Transform> rest_;
  std::vector<std::vector<int>> children_;
  std::vector<int> height_;   // joints on the longest path down
  std::vector<int> subtree_;  // joints in the subtree, itself included
  // Mirrored limb pairs among each joint's children.
  std::vector<std::vector<LimbPair>> leg_pairs_;
  std::vector<std::vector<LimbPair>> arm_pairs_;
};

}  // namespace

absl::StatusOr<TopologyBindings> BindByTopology(const Skeleton& skeleton,
                                                const std::vector<char>& name_sides,
                                                const Motion* motion) {
  if (static_cast<int>(name_sides.size()) != skeleton.size()) {
    return absl::InvalidArgumentError("BindByTopology: one name side per joint");
  }
  if (motion != nullptr) RETURN_IF_ERROR(motion->Validate(skeleton));
  TopologySearch search(skeleton, name_sides, motion);
  return search.Run();
}

}  // namespace retarget
