#include "model/tools/command_line.h"

#include <cmath>
#include <cstdlib>

#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"

namespace retarget {

std::string CommandLine::Get(const std::string& flag, const std::string& fallback) const {
  auto it = values.find(flag);
  return it == values.end() ? fallback : it->second;
}

absl::StatusOr<double> CommandLine::GetDouble(const std::string& flag, double fallback) const {
  auto it = values.find(flag);
  if (it == values.end()) return fallback;
  double value = 0;
  if (!absl::SimpleAtod(it->second, &value) || !std::isfinite(value)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("--%s expects a number, got '%s'", flag, it->second));
  }
  return value;
}

absl::StatusOr<bool> CommandLine::GetOnOff(const std::string& flag, bool fallback) const {
  auto it = values.find(flag);
  if (it == values.end()) return fallback;
  if (it->second == "on") return true;
  if (it->second == "off") return false;
  return absl::InvalidArgumentError(
      absl::StrFormat("--%s expects on or off, got '%s'", flag, it->second));
}

absl::StatusOr<int> CommandLine::GetInt(const std::string& flag, int fallback) const {
  auto it = values.find(flag);
  if (it == values.end()) return fallback;
  int value = 0;
  if (!absl::SimpleAtoi(it->second, &value)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("--%s expects an integer, got '%s'", flag, it->second));
  }
  return value;
}

absl::StatusOr<CommandLine> ParseCommandLine(const std::vector<std::string>& args,
                                             const FlagSpec& spec) {
  CommandLine out;
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string& arg = args[i];
    if (arg.rfind("--", 0) != 0) {
      out.positional.push_back(arg);
      continue;
    }
    std::string name = arg.substr(2);
    std::string value;
    bool has_inline_value = false;
    if (const size_t eq = name.find('='); eq != std::string::npos) {
      value = name.substr(eq + 1);
      name = name.substr(0, eq);
      has_inline_value = true;
    }
    if (spec.switch_flags.count(name)) {
      if (has_inline_value) {
        return absl::InvalidArgumentError(absl::StrFormat("--%s takes no value", name));
      }
      out.switches.insert(name);
      continue;
    }
    if (!spec.value_flags.count(name)) {
      std::set<std::string> all = spec.value_flags;
      all.insert(spec.switch_flags.begin(), spec.switch_flags.end());
      return absl::InvalidArgumentError(
          absl::StrFormat("unknown flag --%s (known: --%s)", name, absl::StrJoin(all, ", --")));
    }
    if (!has_inline_value) {
      // A following "--flag" is not taken as the value: "--out --json" would
      // otherwise write to a file called "--json". Such values can still be
      // given as --name=--value.
      if (i + 1 >= args.size() || args[i + 1].rfind("--", 0) == 0) {
        return absl::InvalidArgumentError(absl::StrFormat("--%s needs a value", name));
      }
      value = args[++i];
    }
    out.values[name] = value;
  }
  for (const std::string& name : spec.required) {
    if (!out.Has(name)) {
      return absl::InvalidArgumentError(absl::StrFormat("missing required flag --%s", name));
    }
  }
  return out;
}

}  // namespace retarget
