// What the JSON fuzzers check of an accepted input: written back and read again,
// it gives the same JSON (abort, printing both, if not; libFuzzer keeps the input).
#pragma once

#include <cstdio>
#include <cstdlib>
#include <string>

#include <nlohmann/json.hpp>

#include "absl/status/statusor.h"

namespace retarget::fuzz {

// `written`: the accepted value as JSON; `again`: `written` read back; `to_json`
// writes a value.
template <typename T, typename ToJson>
void CheckRoundTrip(const char* what, const nlohmann::json& written,
                    const absl::StatusOr<T>& again, ToJson to_json) {
  if (again.ok() && to_json(*again) == written) return;
  std::fprintf(stderr, "%s does not round-trip: %s\n%s\n", what,
               again.ok() ? "differs" : std::string(again.status().message()).c_str(),
               written.dump().c_str());
  std::abort();
}

}  // namespace retarget::fuzz
