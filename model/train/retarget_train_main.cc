// retarget-train --config CONFIG.json --data DATA_DIR --out MODELS_DIR
// The training job (model/train/trainer.h). Resumes from the newest version of
// MODELS_DIR/<model_name> when there is one. Progress on stderr (in place on a
// TTY), notes on stdout, the JSONL log in MODELS_DIR/<model_name>/train_log.jsonl.
#include <unistd.h>

#include <cstdio>
#include <cstring>
#include <iostream>
#include <string>

#include "model/train/trainer.h"
#include "model/train/training_config.h"

namespace {

constexpr char kUsage[] =
    "usage: retarget-train --config CONFIG.json --data DATA_DIR --out MODELS_DIR\n";

}  // namespace

int main(int argc, char** argv) {
  std::string config_path, data_dir, models_dir;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&](std::string* out) {
      if (i + 1 >= argc) return false;
      *out = argv[++i];
      return true;
    };
    bool ok = true;
    if (arg == "--config") {
      ok = value(&config_path);
    } else if (arg == "--data") {
      ok = value(&data_dir);
    } else if (arg == "--out") {
      ok = value(&models_dir);
    } else if (arg == "--help" || arg == "-h") {
      std::cout << kUsage;
      return 0;
    } else {
      std::cerr << "retarget-train: unknown argument '" << arg << "'\n" << kUsage;
      return 2;
    }
    if (!ok) {
      std::cerr << "retarget-train: " << arg << " needs a value\n" << kUsage;
      return 2;
    }
  }
  if (config_path.empty() || data_dir.empty() || models_dir.empty()) {
    std::cerr << "retarget-train: --config, --data and --out are required\n" << kUsage;
    return 2;
  }
  absl::StatusOr<retarget::TrainingConfig> config = retarget::LoadTrainingConfig(config_path);
  if (!config.ok()) {
    std::cerr << "retarget-train: " << config.status().message() << "\n";
    return 1;
  }
  absl::StatusOr<std::unique_ptr<retarget::Trainer>> trainer =
      retarget::Trainer::Create(*config, {data_dir, models_dir}, &std::cout, &std::cerr);
  if (!trainer.ok()) {
    std::cerr << "retarget-train: " << trainer.status().message() << "\n";
    return 1;
  }
  (*trainer)->set_progress_in_place(isatty(fileno(stderr)) != 0);
  absl::StatusOr<std::string> dir = (*trainer)->Run();
  if (!dir.ok()) {
    std::cerr << "\nretarget-train: " << dir.status().message() << "\n";
    return 1;
  }
  std::cout << "model: " << *dir << "\n";
  return 0;
}
