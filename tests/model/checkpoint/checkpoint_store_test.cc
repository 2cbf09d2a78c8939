#include "model/checkpoint/checkpoint_store.h"

#include <unistd.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "model/checkpoint/sha256.h"

namespace retarget {
namespace {

namespace fs = std::filesystem;
using ::testing::ElementsAre;
using ::testing::HasSubstr;
using ::testing::IsEmpty;

class CheckpointStoreTest : public ::testing::Test {
 protected:
  void SetUp() override {
    const ::testing::TestInfo* info = ::testing::UnitTest::GetInstance()->current_test_info();
    models_dir_ = (fs::path(::testing::TempDir()) /
                   (std::string("ckpt_") + info->name() + "_" + std::to_string(::getpid())))
                      .string();
    fs::remove_all(models_dir_);
    fs::create_directories(models_dir_);
  }
  void TearDown() override { fs::remove_all(models_dir_); }

  static Manifest BaseManifest() {
    Manifest m;
    m.variant = "nkn";
    m.network_config = {{"hidden", 8}};
    m.training_step = 100;
    return m;
  }

  static WriteWeightsFn WriteText(std::string text) {
    return [text](const std::string& path) {
      std::ofstream out(path, std::ios::binary);
      out << text;
      return out ? absl::OkStatus() : absl::InternalError("write failed");
    };
  }

  std::string Write(std::string_view name, std::optional<int64_t> version,
                    const std::string& weights = "weights-bytes") {
    absl::StatusOr<std::string> dir = CheckpointWriter::WriteVersion(
        models_dir_, name, version, BaseManifest(), WriteText(weights));
    EXPECT_TRUE(dir.ok()) << dir.status();
    return dir.ok() ? *dir : "";
  }

  std::vector<std::string> Entries(const std::string& dir) {
    std::vector<std::string> names;
    for (const auto& e : fs::directory_iterator(dir)) names.push_back(e.path().filename().string());
    std::sort(names.begin(), names.end());
    return names;
  }

  std::string models_dir_;
};

TEST_F(CheckpointStoreTest, WriteThenRead) {
  const std::string dir = Write("nkn", std::nullopt, "hello weights");
  EXPECT_EQ(dir, models_dir_ + "/nkn/1");
  EXPECT_THAT(Entries(dir), ElementsAre("manifest.json", "weights.pt"));
  absl::StatusOr<LoadedCheckpoint> loaded = ReadCheckpoint(dir);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ(loaded->manifest.model_name, "nkn");
  EXPECT_EQ(loaded->manifest.version, 1);
  EXPECT_EQ(loaded->manifest.weights_sha256, Sha256Hex("hello weights"));
  EXPECT_EQ(loaded->manifest.weights_size_bytes, 13);
  EXPECT_EQ(loaded->manifest.training_step, 100);
  EXPECT_FALSE(loaded->manifest.created_at.empty());
  EXPECT_EQ(loaded->weights_path, dir + "/weights.pt");
  // Next versions count up; no temp folder is left behind.
  EXPECT_EQ(Write("nkn", std::nullopt), models_dir_ + "/nkn/2");
  EXPECT_EQ(Write("nkn", 10), models_dir_ + "/nkn/10");
  EXPECT_EQ(Write("nkn", std::nullopt), models_dir_ + "/nkn/11");
  EXPECT_THAT(Entries(models_dir_ + "/nkn"), ElementsAre("1", "10", "11", "2"));
}

TEST_F(CheckpointStoreTest, ExplicitExistingVersionIsAlreadyExistsAndUntouched) {
  const std::string dir = Write("m", 3, "first");
  absl::StatusOr<std::string> again =
      CheckpointWriter::WriteVersion(models_dir_, "m", 3, BaseManifest(), WriteText("second"));
  EXPECT_EQ(again.status().code(), absl::StatusCode::kAlreadyExists);
  absl::StatusOr<LoadedCheckpoint> loaded = ReadCheckpoint(dir);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_EQ(loaded->manifest.weights_sha256, Sha256Hex("first"));
  EXPECT_THAT(Entries(models_dir_ + "/m"), ElementsAre("3"));
}

TEST_F(CheckpointStoreTest, FailingWeightsWriterLeavesNothing) {
  absl::StatusOr<std::string> dir = CheckpointWriter::WriteVersion(
      models_dir_, "m", std::nullopt, BaseManifest(), [](const std::string& path) {
        std::ofstream(path) << "half";
        return absl::InternalError("disk full");
      });
  EXPECT_EQ(dir.status().code(), absl::StatusCode::kInternal);
  EXPECT_THAT(dir.status().message(), HasSubstr("disk full"));
  EXPECT_THAT(Entries(models_dir_ + "/m"), IsEmpty());
  // A writer that "succeeds" without creating the file fails too, and cleans up.
  dir = CheckpointWriter::WriteVersion(models_dir_, "m", std::nullopt, BaseManifest(),
                                       [](const std::string&) { return absl::OkStatus(); });
  EXPECT_FALSE(dir.ok());
  EXPECT_THAT(Entries(models_dir_ + "/m"), IsEmpty());
  absl::StatusOr<std::vector<int64_t>> versions = ListVersions(models_dir_, "m");
  ASSERT_TRUE(versions.ok());
  EXPECT_THAT(*versions, IsEmpty());
}

TEST_F(CheckpointStoreTest, StaleTempFoldersAndJunkAreIgnored) {
  Write("m", 1);
  Write("m", 9);
  // What a trainer killed before the rename leaves behind: a complete-looking
  // temp folder. And junk: non-numeric names, leading zeros, a numeric folder
  // without a manifest, a numeric file.
  const fs::path model = fs::path(models_dir_) / "m";
  fs::copy(model / "9", model / ".tmp-12-999-abcdef");
  fs::create_directories(model / "latest");
  fs::copy(model / "9", model / "010");
  fs::create_directories(model / "11");
  std::ofstream(model / "13") << "x";
  absl::StatusOr<std::vector<int64_t>> versions = ListVersions(models_dir_, "m");
  ASSERT_TRUE(versions.ok()) << versions.status();
  EXPECT_THAT(*versions, ElementsAre(1, 9));
  absl::StatusOr<std::string> resolved = ResolveModelPath(model.string());
  ASSERT_TRUE(resolved.ok()) << resolved.status();
  EXPECT_EQ(*resolved, (model / "9").string());
  // The next version skips the manifest-less "11" folder rather than failing.
  EXPECT_EQ(Write("m", std::nullopt), (model / "10").string());
  EXPECT_EQ(Write("m", std::nullopt), (model / "12").string());
}

TEST_F(CheckpointStoreTest, ResolveModelPathPicksNumericallyNewest) {
  Write("m", 9);
  Write("m", 10);
  Write("m", 2);
  const std::string model = models_dir_ + "/m";
  absl::StatusOr<std::string> resolved = ResolveModelPath(model);
  ASSERT_TRUE(resolved.ok()) << resolved.status();
  EXPECT_EQ(*resolved, model + "/10");
  resolved = ResolveModelPath(model + "/9");
  ASSERT_TRUE(resolved.ok()) << resolved.status();
  EXPECT_EQ(*resolved, model + "/9");
  EXPECT_EQ(ResolveModelPath(model + "/3").status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(ResolveModelPath(models_dir_ + "/none").status().code(), absl::StatusCode::kNotFound);
  fs::create_directories(models_dir_ + "/empty");
  EXPECT_EQ(ResolveModelPath(models_dir_ + "/empty").status().code(), absl::StatusCode::kNotFound);

  resolved = ResolveModel(models_dir_, "m");
  ASSERT_TRUE(resolved.ok());
  EXPECT_EQ(*resolved, model + "/10");
  resolved = ResolveModel(models_dir_, "m", 2);
  ASSERT_TRUE(resolved.ok());
  EXPECT_EQ(*resolved, model + "/2");
  EXPECT_EQ(ResolveModel(models_dir_, "m", 4).status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(ResolveModel(models_dir_, "../m").status().code(), absl::StatusCode::kInvalidArgument);
}

TEST_F(CheckpointStoreTest, ListModels) {
  Write("b", 1);
  Write("a", 1);
  fs::create_directories(models_dir_ + "/no-versions");
  fs::create_directories(models_dir_ + "/.hidden/1");
  fs::create_directories(models_dir_ + "/bad name");
  absl::StatusOr<std::vector<std::string>> models = ListModels(models_dir_);
  ASSERT_TRUE(models.ok()) << models.status();
  EXPECT_THAT(*models, ElementsAre("a", "b"));
  EXPECT_EQ(ListModels(models_dir_ + "/missing").status().code(), absl::StatusCode::kNotFound);
}

TEST_F(CheckpointStoreTest, BadNamesAreRefusedEverywhere) {
  // MODELS_DIR one level down in a folder of our own, so "../x" would land
  // where nothing else writes (the shared temp folder may hold an "x").
  const std::string models_dir = models_dir_ + "/models";
  fs::create_directories(models_dir);
  const std::string with_nul("x\0y", 3);
  for (const std::string& name :
       {std::string("../x"), std::string("a/b"), std::string(""), std::string("."),
        std::string(".."), with_nul, std::string("\xe6\xa8\xa1\xe5\x9e\x8b")}) {
    absl::StatusOr<std::string> dir = CheckpointWriter::WriteVersion(
        models_dir, name, std::nullopt, BaseManifest(), WriteText("w"));
    EXPECT_EQ(dir.status().code(), absl::StatusCode::kInvalidArgument) << name;
    EXPECT_EQ(ListVersions(models_dir, name).status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_EQ(ResolveModel(models_dir, name).status().code(), absl::StatusCode::kInvalidArgument);
  }
  EXPECT_THAT(Entries(models_dir), IsEmpty());
  EXPECT_FALSE(fs::exists(fs::path(models_dir_) / "x"));
}

TEST_F(CheckpointStoreTest, ConcurrentWritersOfOneVersion) {
  constexpr int kWriters = 8;
  std::atomic<int> ok{0}, already_exists{0}, other{0};
  std::vector<std::thread> threads;
  for (int i = 0; i < kWriters; ++i) {
    threads.emplace_back([&, i] {
      absl::StatusOr<std::string> dir = CheckpointWriter::WriteVersion(
          models_dir_, "race", 5, BaseManifest(), WriteText("writer " + std::to_string(i)));
      if (dir.ok()) {
        ++ok;
      } else if (dir.status().code() == absl::StatusCode::kAlreadyExists) {
        ++already_exists;
      } else {
        ++other;
        ADD_FAILURE() << dir.status();
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(ok, 1);
  EXPECT_EQ(already_exists, kWriters - 1);
  EXPECT_EQ(other, 0);
  EXPECT_THAT(Entries(models_dir_ + "/race"), ElementsAre("5"));
  EXPECT_TRUE(ReadCheckpoint(models_dir_ + "/race/5").ok());
}

TEST_F(CheckpointStoreTest, ConcurrentNextVersionWritersAllLand) {
  constexpr int kWriters = 8;
  std::vector<std::thread> threads;
  std::atomic<int> failures{0};
  for (int i = 0; i < kWriters; ++i) {
    threads.emplace_back([&] {
      absl::StatusOr<std::string> dir = CheckpointWriter::WriteVersion(
          models_dir_, "race", std::nullopt, BaseManifest(), WriteText("w"));
      if (!dir.ok()) {
        ++failures;
        ADD_FAILURE() << dir.status();
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(failures, 0);
  absl::StatusOr<std::vector<int64_t>> versions = ListVersions(models_dir_, "race");
  ASSERT_TRUE(versions.ok());
  EXPECT_THAT(*versions, ElementsAre(1, 2, 3, 4, 5, 6, 7, 8));
  for (int64_t v : *versions) {
    absl::StatusOr<LoadedCheckpoint> loaded =
        ReadCheckpoint(models_dir_ + "/race/" + std::to_string(v));
    ASSERT_TRUE(loaded.ok()) << loaded.status();
    EXPECT_EQ(loaded->manifest.version, v);
  }
  EXPECT_THAT(Entries(models_dir_ + "/race"), ::testing::SizeIs(kWriters));
}

// --- ReadCheckpoint error paths ---------------------------------------------

std::string ReadText(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream s;
  s << in.rdbuf();
  return s.str();
}

TEST_F(CheckpointStoreTest, ReadMissingFolderManifestOrWeights) {
  EXPECT_EQ(ReadCheckpoint(models_dir_ + "/m/1").status().code(), absl::StatusCode::kNotFound);
  const std::string dir = Write("m", 1);
  fs::remove(dir + "/weights.pt");
  absl::Status status = ReadCheckpoint(dir).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(status.message(), HasSubstr("weights.pt"));
  fs::remove(dir + "/manifest.json");
  status = ReadCheckpoint(dir).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(status.message(), HasSubstr("manifest.json"));
}

TEST_F(CheckpointStoreTest, ReadCorruptOrTruncatedWeightsIsDataLoss) {
  const std::string dir = Write("m", 1, "0123456789");
  std::ofstream(dir + "/weights.pt", std::ios::binary) << "01234";
  absl::Status status = ReadCheckpoint(dir).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(status.message(), HasSubstr("truncated"));
  std::ofstream(dir + "/weights.pt", std::ios::binary) << "0123456780";  // same size
  status = ReadCheckpoint(dir).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kDataLoss);
  EXPECT_THAT(status.message(), HasSubstr("SHA-256"));
}

TEST_F(CheckpointStoreTest, ReadMalformedManifest) {
  const std::string dir = Write("m", 1);
  const std::string manifest_path = dir + "/manifest.json";
  const std::string text = ReadText(manifest_path);
  // Truncated JSON (a partial copy).
  std::ofstream(manifest_path, std::ios::binary) << text.substr(0, text.size() / 2);
  absl::Status status = ReadCheckpoint(dir).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr(manifest_path));
  // A field of the wrong type.
  nlohmann::json j = nlohmann::json::parse(text);
  j["training_step"] = "lots";
  std::ofstream(manifest_path, std::ios::binary) << j.dump();
  status = ReadCheckpoint(dir).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("'training_step'"));
  EXPECT_THAT(status.message(), HasSubstr(manifest_path));
  // A version that disagrees with the folder (a folder copied by hand).
  j = nlohmann::json::parse(text);
  j["version"] = 2;
  std::ofstream(manifest_path, std::ios::binary) << j.dump();
  status = ReadCheckpoint(dir).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("'version'"));
  // A weights_file that tries to leave the folder.
  j = nlohmann::json::parse(text);
  j["weights_file"] = "../../x";
  std::ofstream(manifest_path, std::ios::binary) << j.dump();
  EXPECT_EQ(ReadCheckpoint(dir).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST_F(CheckpointStoreTest, ReadNewerFormatIsFailedPrecondition) {
  const std::string dir = Write("m", 1);
  nlohmann::json j = nlohmann::json::parse(ReadText(dir + "/manifest.json"));
  j["format_version"] = 99;
  std::ofstream(dir + "/manifest.json", std::ios::binary) << j.dump();
  const absl::Status status = ReadCheckpoint(dir).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(status.message(), HasSubstr("format_version 99"));
}

TEST_F(CheckpointStoreTest, WriteNeedsAnExistingModelsDir) {
  absl::StatusOr<std::string> dir = CheckpointWriter::WriteVersion(
      models_dir_ + "/missing", "m", std::nullopt, BaseManifest(), WriteText("w"));
  EXPECT_EQ(dir.status().code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace retarget
