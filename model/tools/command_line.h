// A small "tool COMMAND --flag value --switch" parser shared by the CLIs.
#pragma once

#include <map>
#include <set>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace retarget {

struct FlagSpec {
  std::set<std::string> value_flags;   // --name VALUE (or --name=VALUE)
  std::set<std::string> switch_flags;  // --name
  std::set<std::string> required;      // value flags that must be given
};

struct CommandLine {
  std::map<std::string, std::string> values;
  std::set<std::string> switches;
  std::vector<std::string> positional;

  bool Has(const std::string& flag) const { return values.count(flag) > 0; }
  std::string Get(const std::string& flag, const std::string& fallback = "") const;
  bool Switch(const std::string& flag) const { return switches.count(flag) > 0; }
  // The flag as a number; InvalidArgument naming the flag when it is not one.
  absl::StatusOr<double> GetDouble(const std::string& flag, double fallback) const;
  absl::StatusOr<int> GetInt(const std::string& flag, int fallback) const;
  // "on" / "off"; InvalidArgument naming the flag for anything else.
  absl::StatusOr<bool> GetOnOff(const std::string& flag, bool fallback) const;
};

// Parses args (without the program and command words). Unknown flags, missing
// values (a value flag last, or followed by a "--" word: use --name=--value for
// such values) and missing required flags are InvalidArgument naming the flag.
absl::StatusOr<CommandLine> ParseCommandLine(const std::vector<std::string>& args,
                                             const FlagSpec& spec);

}  // namespace retarget
