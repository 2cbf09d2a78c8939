// libFuzzer target: a training config file as `retarget-train --config` reads
// it (LoadTrainingConfig: JSON with comments, TrainingConfigFromJson with the
// network's keys, Validate). Whatever is accepted must write back
// (TrainingConfigToJson) and read again to an equal JSON (it aborts, printing
// both, if not). Any input must give a value or an error naming the key,
// never a crash, a hang or a leak.
#include <cstddef>
#include <cstdint>
#include <string>

#include "fuzz/fuzz_file.h"
#include "fuzz/round_trip.h"
#include "model/train/training_config.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string path = retarget::fuzz::WriteInput(data, size, ".json");
  absl::StatusOr<retarget::TrainingConfig> config = retarget::LoadTrainingConfig(path);
  if (!config.ok()) return 0;
  const nlohmann::json written = retarget::TrainingConfigToJson(*config);
  absl::StatusOr<retarget::TrainingConfig> again =
      retarget::TrainingConfigFromJson(written, "rewritten");
  retarget::fuzz::CheckRoundTrip("config", written, again, retarget::TrainingConfigToJson);
  return 0;
}
