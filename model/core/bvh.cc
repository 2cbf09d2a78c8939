#include "model/core/bvh.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdint>
#include <fstream>
#include <optional>
#include <sstream>
#include <unordered_set>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "model/core/euler.h"
#include "model/core/forward_kinematics.h"
#include "model/core/status_macros.h"

namespace retarget {
namespace {

bool IsSpace(char c) { return c == ' ' || c == '\t' || c == '\r' || c == '\v' || c == '\f'; }

// Splits on whitespace; tokens view into `line`.
void Tokenize(std::string_view line, std::vector<std::string_view>* out) {
  out->clear();
  size_t i = 0;
  while (i < line.size()) {
    while (i < line.size() && IsSpace(line[i])) ++i;
    const size_t start = i;
    while (i < line.size() && !IsSpace(line[i])) ++i;
    if (i > start) out->push_back(line.substr(start, i - start));
  }
}

std::string_view Trim(std::string_view s) {
  while (!s.empty() && IsSpace(s.front())) s.remove_prefix(1);
  while (!s.empty() && IsSpace(s.back())) s.remove_suffix(1);
  return s;
}

// Error text quotes tokens; long or odd ones are cut so messages stay readable.
std::string Quote(std::string_view token) {
  std::string out = "'";
  for (size_t i = 0; i < token.size() && i < 40; ++i) {
    const unsigned char c = token[i];
    out += (c >= 0x20 && c < 0x7f) ? static_cast<char>(c) : '?';
  }
  if (token.size() > 40) out += "...";
  return out + "'";
}

enum class NumberError { kNone, kNotNumeric, kNotFinite };

NumberError ParseDouble(std::string_view token, double* value) {
  std::string_view t = token;
  // from_chars rejects a leading '+', which some exporters write.
  if (t.size() > 1 && t[0] == '+') t.remove_prefix(1);
  const auto [ptr, ec] = std::from_chars(t.data(), t.data() + t.size(), *value);
  if (ec == std::errc::result_out_of_range) return NumberError::kNotFinite;
  if (ec != std::errc() || ptr != t.data() + t.size()) return NumberError::kNotNumeric;
  return std::isfinite(*value) ? NumberError::kNone : NumberError::kNotFinite;
}

std::optional<Channel> ParseChannel(std::string_view name) {
  static constexpr std::pair<std::string_view, Channel> kNames[] = {
      {"Xposition", Channel::kXposition}, {"Yposition", Channel::kYposition},
      {"Zposition", Channel::kZposition}, {"Xrotation", Channel::kXrotation},
      {"Yrotation", Channel::kYrotation}, {"Zrotation", Channel::kZrotation}};
  for (const auto& [text, channel] : kNames) {
    if (name == text) return channel;
  }
  return std::nullopt;
}

bool IsPosition(Channel c) { return static_cast<int>(c) <= static_cast<int>(Channel::kZposition); }
// 0, 1, 2 for X, Y, Z of either kind.
int AxisOf(Channel c) { return static_cast<int>(c) % 3; }

// Walks the text line by line and token by token, keeping line numbers.
class Parser {
 public:
  Parser(std::string_view text, std::string_view filename) : filename_(filename) {
    size_t start = 0;
    // \n, \r\n and a lone \r all end a line.
    for (size_t i = 0; i < text.size(); ++i) {
      if (text[i] == '\n' || text[i] == '\r') {
        lines_.push_back(text.substr(start, i - start));
        if (text[i] == '\r' && i + 1 < text.size() && text[i + 1] == '\n') ++i;
        start = i + 1;
      }
    }
    if (start < text.size()) lines_.push_back(text.substr(start));
  }

  absl::StatusOr<Animation> Parse();

 private:
  absl::Status Error(int line, const std::string& problem) const {
    return absl::InvalidArgumentError(absl::StrCat(filename_, ":", line, ": ", problem));
  }
  // 1-based number of the line holding the current token (or the last line).
  int LineNumber() const { return static_cast<int>(std::min(line_, lines_.size())) + 1; }
  int LastLine() const { return std::max<int>(1, static_cast<int>(lines_.size())); }

  // Moves to the next token, crossing lines; false at end of text.
  bool Advance() {
    while (token_ >= tokens_.size()) {
      if (line_loaded_) ++line_;
      if (line_ >= lines_.size()) return false;
      Tokenize(lines_[line_], &tokens_);
      token_ = 0;
      line_loaded_ = true;
    }
    return true;
  }
  std::optional<std::string_view> Next() {
    if (!Advance()) return std::nullopt;
    return tokens_[token_++];
  }
  // The rest of the current line, trimmed; consumes it.
  std::string_view RestOfLine() {
    if (token_ >= tokens_.size()) return {};
    const std::string_view line = lines_[line_];
    const std::string_view first = tokens_[token_];
    token_ = tokens_.size();
    return Trim(line.substr(first.data() - line.data()));
  }
  absl::StatusOr<double> NextNumber(const char* what) {
    const std::optional<std::string_view> token = Next();
    if (!token) return Error(LastLine(), absl::StrCat("file ends inside ", what));
    double value = 0.0;
    switch (ParseDouble(*token, &value)) {
      case NumberError::kNone:
        return value;
      case NumberError::kNotFinite:
        return Error(LineNumber(), absl::StrCat(what, " value ", Quote(*token),
                                                " is not finite or out of range"));
      case NumberError::kNotNumeric:
        break;
    }
    return Error(LineNumber(), absl::StrCat(what, " value ", Quote(*token), " is not a number"));
  }

  absl::Status ParseHierarchy();
  absl::Status ParseJointBody(int joint);
  absl::Status ParseMotion();

  std::string filename_;
  std::vector<std::string_view> lines_;
  size_t line_ = 0;
  bool line_loaded_ = false;
  std::vector<std::string_view> tokens_;
  size_t token_ = 0;

  Animation animation_;
  std::unordered_set<std::string_view> names_;
  size_t channel_total_ = 0;
};

absl::Status CheckText(std::string_view text, std::string_view filename) {
  int line = 1;
  for (const char ch : text) {
    const unsigned char c = static_cast<unsigned char>(ch);
    if (c == '\n') ++line;
    if ((c < 0x20 && c != '\n' && c != '\r' && c != '\t' && c != '\v' && c != '\f') || c == 0x7f) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "%s:%d: binary data (byte 0x%02x) in a text BVH file", filename, line, c));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<Animation> Parser::Parse() {
  animation_.source = filename_;
  const std::optional<std::string_view> first = Next();
  if (!first) return Error(1, "empty file");
  if (*first != "HIERARCHY") {
    return Error(LineNumber(), absl::StrCat("expected HIERARCHY, got ", Quote(*first)));
  }
  RETURN_IF_ERROR(ParseHierarchy());
  RETURN_IF_ERROR(ParseMotion());
  return std::move(animation_);
}

absl::Status Parser::ParseHierarchy() {
  Skeleton& skeleton = animation_.skeleton;
  while (true) {
    const std::optional<std::string_view> token = Next();
    if (!token) return Error(LastLine(), "file ends before MOTION");
    if (*token == "MOTION") break;
    if (*token == "}") return Error(LineNumber(), "unbalanced braces: '}' without a joint");
    if (*token == "JOINT" || *token == "OFFSET" || *token == "CHANNELS" || *token == "End") {
      return Error(LineNumber(), absl::StrCat("unbalanced braces: ", Quote(*token),
                                              " outside any ROOT block (one '}' too many?)"));
    }
    if (*token != "ROOT") {
      return Error(LineNumber(), absl::StrCat("expected ROOT or MOTION, got ", Quote(*token)));
    }
    Joint root;
    root.parent = -1;
    skeleton.joints.push_back(std::move(root));
    RETURN_IF_ERROR(ParseJointBody(skeleton.size() - 1));
  }
  if (skeleton.joints.empty()) return Error(LineNumber(), "hierarchy has no ROOT");
  return absl::OkStatus();
}

// Parses "<name> { OFFSET ... CHANNELS ... JOINT ... End Site ... }" after the
// ROOT keyword. Iterative (an explicit stack) so deep nesting cannot overflow.
absl::Status Parser::ParseJointBody(int root) {
  Skeleton& skeleton = animation_.skeleton;
  struct Open {
    int joint;  // -1 for an End Site block
    int line;
  };
  std::vector<Open> stack;

  // Reads the joint name (the rest of the line, so names may hold spaces) and
  // the opening brace; `joint` is already in the skeleton.
  auto open_joint = [&](int joint, const char* keyword) -> absl::Status {
    const int line = LineNumber();
    std::string_view name = RestOfLine();
    bool brace = false;
    if (!name.empty() && name.back() == '{') {
      name = Trim(name.substr(0, name.size() - 1));
      brace = true;
    }
    if (name.empty()) return Error(line, absl::StrCat(keyword, " without a joint name"));
    if (!names_.insert(name).second) {
      return Error(line, absl::StrCat("duplicate joint name ", Quote(name)));
    }
    skeleton.joints[joint].name = std::string(name);
    if (!brace) {
      const std::optional<std::string_view> t = Next();
      if (!t) return Error(LastLine(), absl::StrCat("file ends after ", keyword, " ", Quote(name)));
      if (*t != "{") {
        return Error(LineNumber(), absl::StrCat("expected '{' after ", keyword, " ", Quote(name),
                                                ", got ", Quote(*t)));
      }
    }
    stack.push_back({joint, line});
    return absl::OkStatus();
  };

  RETURN_IF_ERROR(open_joint(root, "ROOT"));
  while (!stack.empty()) {
    const std::optional<std::string_view> token = Next();
    if (!token) {
      return Error(LastLine(), absl::StrCat("unbalanced braces: file ends inside the block opened "
                                            "on line ",
                                            stack.back().line));
    }
    const int joint = stack.back().joint;
    if (*token == "}") {
      stack.pop_back();
    } else if (*token == "OFFSET") {
      glm::dvec3 offset;
      for (int i = 0; i < 3; ++i) {
        ASSIGN_OR_RETURN(offset[i], NextNumber("OFFSET"));
      }
      if (joint < 0) {
        skeleton.joints[stack[stack.size() - 2].joint].end_site = offset;
      } else {
        skeleton.joints[joint].rest.translation = offset;
      }
    } else if (*token == "CHANNELS") {
      const int line = LineNumber();
      if (joint < 0) return Error(line, "CHANNELS inside an End Site");
      if (!skeleton.joints[joint].channels.empty()) {
        return Error(line, "second CHANNELS line for one joint");
      }
      // The names are the rest of the line, so a count disagreeing with them
      // is caught here instead of swallowing the next keyword.
      const std::optional<std::string_view> count_token = Next();
      if (!count_token || LineNumber() != line) return Error(line, "CHANNELS without a count");
      int count = -1;
      const auto [ptr, ec] =
          std::from_chars(count_token->data(), count_token->data() + count_token->size(), count);
      if (ec != std::errc() || ptr != count_token->data() + count_token->size() || count < 0 ||
          count > 6) {
        return Error(line, absl::StrCat("CHANNELS count ", Quote(*count_token),
                                        " is not a number from 0 to 6"));
      }
      std::vector<std::string_view> names;
      while (token_ < tokens_.size()) names.push_back(tokens_[token_++]);
      if (static_cast<int>(names.size()) != count) {
        return Error(line, absl::StrFormat("CHANNELS says %d channels but names %d", count,
                                           static_cast<int>(names.size())));
      }
      std::vector<Channel>& channels = skeleton.joints[joint].channels;
      for (std::string_view name : names) {
        const std::optional<Channel> channel = ParseChannel(name);
        if (!channel) return Error(line, absl::StrCat("unknown channel name ", Quote(name)));
        for (Channel seen : channels) {
          if (seen == *channel) return Error(line, absl::StrCat("duplicate channel ", Quote(name)));
        }
        channels.push_back(*channel);
      }
      channel_total_ += channels.size();
    } else if (*token == "JOINT") {
      if (joint < 0) return Error(LineNumber(), "JOINT inside an End Site");
      Joint child;
      child.parent = joint;
      skeleton.joints.push_back(std::move(child));
      RETURN_IF_ERROR(open_joint(skeleton.size() - 1, "JOINT"));
    } else if (*token == "End") {
      const int line = LineNumber();
      if (joint < 0) return Error(line, "End Site inside an End Site");
      const std::optional<std::string_view> site = Next();
      if (!site || *site != "Site") return Error(line, "expected 'Site' after 'End'");
      const std::optional<std::string_view> brace = Next();
      if (!brace || *brace != "{") return Error(line, "expected '{' after End Site");
      stack.push_back({-1, line});
    } else if (*token == "MOTION") {
      return Error(LineNumber(), absl::StrCat("unbalanced braces: MOTION inside the block opened "
                                              "on line ",
                                              stack.back().line, " (missing '}')"));
    } else if (*token == "{") {
      return Error(LineNumber(), "unbalanced braces: '{' without ROOT, JOINT or End Site");
    } else {
      return Error(LineNumber(), absl::StrCat("unexpected ", Quote(*token), " in the hierarchy"));
    }
  }
  return absl::OkStatus();
}

absl::Status Parser::ParseMotion() {
  const int motion_line = LineNumber();
  // "Frames: N" and "Frame Time: T" each on their own line after MOTION.
  const std::optional<std::string_view> frames_key = Next();
  if (!frames_key || *frames_key != "Frames:") {
    return Error(frames_key ? LineNumber() : motion_line, "expected 'Frames:' after MOTION");
  }
  const int frames_line = LineNumber();
  const std::optional<std::string_view> frames_token = Next();
  int64_t frames = -1;
  if (frames_token && LineNumber() == frames_line) {
    const auto [ptr, ec] =
        std::from_chars(frames_token->data(), frames_token->data() + frames_token->size(), frames);
    if (ec != std::errc() || ptr != frames_token->data() + frames_token->size()) frames = -1;
  }
  if (frames < 0) {
    return Error(frames_line, absl::StrCat("Frames: needs a non-negative whole number, got ",
                                           frames_token ? Quote(*frames_token) : "nothing"));
  }
  const std::optional<std::string_view> frame_key = Next();
  const std::optional<std::string_view> time_key = Next();
  if (!frame_key || !time_key || *frame_key != "Frame" || *time_key != "Time:") {
    return Error(frame_key ? LineNumber() : LastLine(), "expected 'Frame Time:' after Frames:");
  }
  const int time_line = LineNumber();
  if (token_ >= tokens_.size()) return Error(time_line, "Frame Time: has no value");
  ASSIGN_OR_RETURN(const double frame_time, NextNumber("Frame Time"));
  if (!(frame_time > 0.0)) {
    return Error(time_line, absl::StrFormat("Frame Time %g is not positive", frame_time));
  }
  if (token_ < tokens_.size()) {
    return Error(time_line,
                 absl::StrCat("unexpected ", Quote(tokens_[token_]), " after Frame Time"));
  }
  animation_.motion.fps = 1.0 / frame_time;
  if (!std::isfinite(animation_.motion.fps)) {
    return Error(time_line, absl::StrFormat("Frame Time %g is too small", frame_time));
  }

  // Frame lines are the non-blank lines after Frame Time; count them before
  // reserving so a bogus Frames: cannot make us allocate.
  std::vector<size_t> frame_lines;
  for (size_t l = line_ + 1; l < lines_.size(); ++l) {
    if (!Trim(lines_[l]).empty()) {
      if (static_cast<int64_t>(frame_lines.size()) == frames) {
        return Error(static_cast<int>(l) + 1,
                     absl::StrFormat("more frame lines than Frames: %d (line %d) says", frames,
                                     frames_line));
      }
      frame_lines.push_back(l);
    }
  }
  if (static_cast<int64_t>(frame_lines.size()) < frames) {
    return Error(LastLine(),
                 absl::StrFormat("truncated MOTION block: Frames: %d (line %d) but only %d frame "
                                 "lines",
                                 frames, frames_line, static_cast<int>(frame_lines.size())));
  }
  if (frames > 0 && channel_total_ == 0) {
    return Error(frames_line, "frames given but no joint has CHANNELS");
  }

  const Skeleton& skeleton = animation_.skeleton;
  Motion& motion = animation_.motion;
  motion.joint_count = skeleton.size();
  const size_t count = frame_lines.size() * static_cast<size_t>(skeleton.size());
  motion.translations.reserve(count);
  motion.rotations.reserve(count);
  std::vector<double> values;
  values.reserve(channel_total_);
  for (const size_t l : frame_lines) {
    const int line = static_cast<int>(l) + 1;
    values.clear();
    Tokenize(lines_[l], &tokens_);
    if (tokens_.size() != channel_total_) {
      return Error(line, absl::StrFormat("frame line has %d values, expected %d",
                                         static_cast<int>(tokens_.size()),
                                         static_cast<int>(channel_total_)));
    }
    for (std::string_view token : tokens_) {
      double value = 0.0;
      switch (ParseDouble(token, &value)) {
        case NumberError::kNone:
          break;
        case NumberError::kNotFinite:
          return Error(
              line, absl::StrCat("frame value ", Quote(token), " is not finite or out of range"));
        case NumberError::kNotNumeric:
          return Error(line, absl::StrCat("frame value ", Quote(token), " is not a number"));
      }
      values.push_back(value);
    }
    size_t v = 0;
    for (const Joint& joint : skeleton.joints) {
      glm::dvec3 translation = joint.rest.translation;
      glm::dquat rotation(1.0, 0.0, 0.0, 0.0);
      for (const Channel channel : joint.channels) {
        const double value = values[v++];
        if (IsPosition(channel)) {
          translation[AxisOf(channel)] = value;
        } else {
          glm::dvec3 axis(0.0);
          axis[AxisOf(channel)] = 1.0;
          rotation = rotation * glm::angleAxis(glm::radians(value), axis);
        }
      }
      motion.translations.push_back(translation);
      motion.rotations.push_back(rotation);
    }
  }
  return absl::OkStatus();
}

// ---------------------------------------------------------------------------
// Writing.

// Shortest text that reads back to exactly `value`.
void AppendExact(double value, std::string* out) {
  char buffer[32];
  const auto result = std::to_chars(buffer, buffer + sizeof(buffer), value);
  out->append(buffer, result.ptr);
}

void AppendNumber(double value, std::string* out) {
  char buffer[32];
  // Nine significant digits: far below 1e-4 units of error for any sane range.
  const auto result =
      std::to_chars(buffer, buffer + sizeof(buffer), value, std::chars_format::general, 9);
  out->append(buffer, result.ptr);
}

bool IsUnit(const glm::dvec3& s) { return s.x == 1.0 && s.y == 1.0 && s.z == 1.0; }

// The scale's one factor when it is uniform: equal components within float32
// rounding of a file (glTF exporters write 1.0000002 beside 0.9999998), else
// none. Baking the mean then moves nothing by more than that rounding.
std::optional<double> UniformScale(const glm::dvec3& s) {
  const double low = std::min({s.x, s.y, s.z});
  const double high = std::max({s.x, s.y, s.z});
  if (!(low > 0.0) || high > low * (1.0 + 1e-5)) return std::nullopt;
  return (s.x + s.y + s.z) / 3.0;
}

// The layout a joint is written with: its own when complete, completed to three
// rotations (and three positions when it has any or needs them) otherwise.
std::vector<Channel> WrittenLayout(const Joint& joint, bool is_root, bool needs_positions) {
  if (joint.channels.empty()) {
    if (is_root || needs_positions) {
      return {Channel::kXposition, Channel::kYposition, Channel::kZposition,
              Channel::kZrotation, Channel::kXrotation, Channel::kYrotation};
    }
    return {Channel::kZrotation, Channel::kXrotation, Channel::kYrotation};
  }
  bool has[6] = {};
  for (Channel c : joint.channels) has[static_cast<int>(c)] = true;
  const bool any_position = has[0] || has[1] || has[2];
  std::vector<Channel> out;
  if (!any_position && needs_positions) {
    out = {Channel::kXposition, Channel::kYposition, Channel::kZposition};
    has[0] = has[1] = has[2] = true;
  }
  out.insert(out.end(), joint.channels.begin(), joint.channels.end());
  for (int c = 0; c < 6; ++c) {
    const bool wanted = c < 3 ? any_position : true;
    if (wanted && !has[c]) out.push_back(static_cast<Channel>(c));
  }
  return out;
}

}  // namespace

absl::StatusOr<Animation> ParseBvh(std::string_view text, std::string_view filename) {
  RETURN_IF_ERROR(CheckText(text, filename));
  // A UTF-8 byte order mark is harmless; skip it.
  if (text.substr(0, 3) == "\xEF\xBB\xBF") text.remove_prefix(3);
  Parser parser(text, filename);
  return parser.Parse();
}

absl::StatusOr<Animation> ReadBvh(const std::string& path) {
  std::ifstream file(path, std::ios::binary);
  if (!file) return absl::NotFoundError(absl::StrCat("cannot open BVH file '", path, "'"));
  std::ostringstream buffer;
  buffer << file.rdbuf();
  if (file.bad()) return absl::DataLossError(absl::StrCat("error reading '", path, "'"));
  return ParseBvh(buffer.str(), path);
}

absl::StatusOr<std::string> FormatBvh(const Animation& animation) {
  const Skeleton& skeleton = animation.skeleton;
  const Motion& motion = animation.motion;
  RETURN_IF_ERROR(skeleton.Validate());
  RETURN_IF_ERROR(motion.Validate(skeleton));
  for (const Joint& joint : skeleton.joints) {
    // The reader takes the rest of the line as the name, less a trailing "{".
    if (joint.name.find_first_of("\r\n") != std::string::npos || Trim(joint.name) != joint.name ||
        (!joint.name.empty() && joint.name.back() == '{')) {
      return absl::InvalidArgumentError(
          absl::StrCat("joint name ", Quote(joint.name),
                       " cannot be written to BVH (line breaks, a trailing brace or "
                       "surrounding spaces)"));
    }
    if (!UniformScale(joint.rest.scale)) {
      return absl::InvalidArgumentError(absl::StrCat(
          "joint '", joint.name,
          "' has a non-uniform or non-positive rest scale; BVH has no scale, and only a "
          "uniform one can be baked into the offsets"));
    }
  }
  for (size_t i = 0; i < motion.scales.size(); ++i) {
    if (!IsUnit(motion.scales[i])) {
      return absl::InvalidArgumentError(
          absl::StrCat("joint '", skeleton.joints[i % motion.joint_count].name,
                       "' has a non-unit animated scale; BVH has no scale"));
    }
  }
  const glm::dvec3 s3 = skeleton.root_parent.scale;
  if (!(s3.x == s3.y && s3.y == s3.z) || !(s3.x > 0.0)) {
    return absl::InvalidArgumentError(
        "root_parent has a non-uniform or non-positive scale; BVH cannot hold it");
  }
  const double scale = s3.x;
  const int n = skeleton.size();
  const int frames = motion.frame_count();

  // BVH rest poses have identity rotations and no scales, so each joint's frame
  // is turned to the world axes of its rest pose and scaled to world units:
  // with G the rest world rotation and S the world (uniform) scale,
  //   offset' = G_parent * S_parent * offset,  q' = G_parent * q * G_joint^-1.
  // The rest pose then looks the same in world space, and so does every frame.
  // The root_parent transform (uniform scale included) folds into the roots;
  // joints' uniform rest scales (glTF rigs such as Mixamo's X Bot) into the
  // offsets below them.
  const std::vector<Transform> rest_world = RestWorld(skeleton);
  std::vector<glm::dquat> g(n), g_parent(n);
  std::vector<double> world_scale(n), parent_scale(n);
  bool baked = scale != 1.0 || skeleton.root_parent.translation != glm::dvec3(0.0);
  for (int j = 0; j < n; ++j) {
    g[j] = glm::normalize(rest_world[j].rotation);
    const int p = skeleton.joints[j].parent;
    g_parent[j] = p < 0 ? glm::normalize(skeleton.root_parent.rotation) : g[p];
    parent_scale[j] = p < 0 ? scale : world_scale[p];
    world_scale[j] = parent_scale[j] * *UniformScale(skeleton.joints[j].rest.scale);
    if (g[j] != glm::dquat(1.0, 0.0, 0.0, 0.0) || world_scale[j] != 1.0) baked = true;
  }
  if (skeleton.root_parent.rotation != glm::dquat(1.0, 0.0, 0.0, 0.0)) baked = true;
  auto bake_translation = [&](int j, const glm::dvec3& t) {
    if (!baked) return t;
    const glm::dvec3 v = g_parent[j] * (parent_scale[j] * t);
    return skeleton.joints[j].parent < 0 ? skeleton.root_parent.translation + v : v;
  };
  auto bake_rotation = [&](int j, const glm::dquat& q) {
    if (!baked) return q;
    return g_parent[j] * q * glm::conjugate(g[j]);
  };

  std::vector<glm::dvec3> offsets(n);
  std::vector<std::vector<Channel>> layouts(n);
  for (int j = 0; j < n; ++j) {
    const Joint& joint = skeleton.joints[j];
    offsets[j] = bake_translation(j, joint.rest.translation);
    bool needs_positions = false;
    for (int f = 0; f < frames && !needs_positions; ++f) {
      const glm::dvec3 d = motion.translation(f, j) - joint.rest.translation;
      const double tolerance = 1e-9 * std::max(1.0, glm::length(joint.rest.translation));
      needs_positions = glm::length(d) > tolerance;
    }
    layouts[j] = WrittenLayout(joint, joint.parent < 0, needs_positions);
  }

  // Children lists once, and an explicit stack, so deep chains cost no recursion.
  std::vector<std::vector<int>> children(n);
  for (int j = 0; j < n; ++j) {
    if (skeleton.joints[j].parent >= 0) children[skeleton.joints[j].parent].push_back(j);
  }
  std::string out = "HIERARCHY\n";
  std::vector<int> order;  // joints in written (depth-first) order
  order.reserve(n);
  auto indent = [&out](size_t depth) { out.append(depth * 2, ' '); };
  auto write_offset = [&](const glm::dvec3& v) {
    out += "OFFSET ";
    AppendExact(v.x, &out);
    out += ' ';
    AppendExact(v.y, &out);
    out += ' ';
    AppendExact(v.z, &out);
    out += '\n';
  };
  struct Item {
    int joint;
    size_t next_child;
  };
  for (int root = 0; root < n; ++root) {
    if (skeleton.joints[root].parent >= 0) continue;
    std::vector<Item> stack = {{root, 0}};
    while (!stack.empty()) {
      Item& item = stack.back();
      const int j = item.joint;
      const size_t depth = stack.size() - 1;
      const Joint& joint = skeleton.joints[j];
      if (item.next_child == 0) {
        order.push_back(j);
        indent(depth);
        absl::StrAppend(&out, joint.parent < 0 ? "ROOT " : "JOINT ", joint.name, "\n");
        indent(depth);
        out += "{\n";
        indent(depth + 1);
        write_offset(offsets[j]);
        indent(depth + 1);
        absl::StrAppend(&out, "CHANNELS ", layouts[j].size());
        for (Channel c : layouts[j]) {
          const std::string_view name = ChannelName(c);
          out += ' ';
          out.append(name.data(), name.size());
        }
        out += '\n';
      }
      if (item.next_child < children[j].size()) {
        const int child = children[j][item.next_child++];
        stack.push_back({child, 0});
        continue;
      }
      if (joint.end_site) {
        indent(depth + 1);
        out += "End Site\n";
        indent(depth + 1);
        out += "{\n";
        indent(depth + 2);
        write_offset(baked ? g[j] * (world_scale[j] * *joint.end_site) : *joint.end_site);
        indent(depth + 1);
        out += "}\n";
      }
      indent(depth);
      out += "}\n";
      // A leaf reaches here with next_child 0; mark it done so it is not reopened.
      stack.pop_back();
    }
  }
  absl::StrAppend(&out, "MOTION\nFrames: ", frames, "\nFrame Time: ");
  AppendExact(1.0 / motion.fps, &out);
  out += '\n';

  std::vector<EulerOrder> orders(n);
  for (int j = 0; j < n; ++j) {
    int k = 0;
    for (Channel c : layouts[j]) {
      if (!IsPosition(c)) orders[j][k++] = AxisOf(c);
    }
  }
  for (int f = 0; f < frames; ++f) {
    bool first = true;
    for (const int j : order) {
      const glm::dvec3 t = bake_translation(j, motion.translation(f, j));
      const glm::dvec3 angles = QuatToEuler(bake_rotation(j, motion.rotation(f, j)), orders[j]);
      int k = 0;
      for (Channel c : layouts[j]) {
        if (!first) out += ' ';
        first = false;
        AppendNumber(IsPosition(c) ? t[AxisOf(c)] : angles[k++], &out);
      }
    }
    out += '\n';
  }
  return out;
}

absl::Status WriteBvh(const Animation& animation, const std::string& path) {
  ASSIGN_OR_RETURN(const std::string text, FormatBvh(animation));
  std::ofstream file(path, std::ios::binary | std::ios::trunc);
  if (!file) return absl::NotFoundError(absl::StrCat("cannot create BVH file '", path, "'"));
  file.write(text.data(), static_cast<std::streamsize>(text.size()));
  file.close();
  if (!file) return absl::DataLossError(absl::StrCat("error writing BVH file '", path, "'"));
  return absl::OkStatus();
}

}  // namespace retarget
