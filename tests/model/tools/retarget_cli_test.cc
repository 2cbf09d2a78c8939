// End-to-end tests of the `retarget` binary (model/tools/retarget_main.cc): runs
// it as a user would and checks exit codes, messages and written files.
#include <sys/wait.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "tests/run_binary.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

// Bounds: the tool writes BVH with 9 significant digits (positions within
// ~2e-5 cm through a chain, see bvh_test) and glTF in float32 (6e-8 relative),
// so a copy that must be exact scores MSEs of ~1e-10 cm2 (BVH) or ~1e-9 (glTF,
// its units): 1e-6 and 1e-4 leave orders of magnitude and still catch a frame
// off by one (MSEs of cm2). Unit conversions are one multiplication (1e-12
// relative); the same retarget written to BVH and to GLB scores the same to
// float32 storage (1e-3 relative of the MSE, far above it, far below a wrong
// animation or frame, which change it by O(1)).

namespace fs = std::filesystem;
using ::testing::AllOf;
using ::testing::ContainsRegex;
using ::testing::HasSubstr;
using ::testing::Not;

using testing::RunResult;

// Runs `retarget ARGS...` and captures its exit code and output.
RunResult Retarget(std::initializer_list<std::string> args) {
  return testing::RunBinary("retarget", args);
}

// Parses the single JSON line `eval --json` prints.
nlohmann::json EvalJson(const RunResult& run) {
  const size_t start = run.output.find('{');
  const size_t end = run.output.rfind('}');
  if (start == std::string::npos || end == std::string::npos || end < start) {
    ADD_FAILURE() << "no JSON object in: " << run.output;
    return nlohmann::json::object();
  }
  nlohmann::json json = nlohmann::json::parse(run.output.substr(start, end - start + 1), nullptr,
                                              /*allow_exceptions=*/false);
  EXPECT_FALSE(json.is_discarded()) << run.output;
  return json;
}

int CountFiles(const std::string& dir, const std::string& extension) {
  int count = 0;
  for (const auto& entry : fs::recursive_directory_iterator(dir)) {
    if (entry.is_regular_file() && entry.path().extension() == extension) ++count;
  }
  return count;
}

// One `generate` run shared by the tests of this suite.
class RetargetCliTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    generated_ = new std::string(testing::MakeTempDir());
    generate_run_ = new RunResult(Retarget({"generate", "--out", *generated_, "--frames", "40"}));
  }
  static void TearDownTestSuite() {
    delete generated_;
    delete generate_run_;
  }
  void SetUp() override {
    ASSERT_TRUE(fs::exists(testing::BinDir() + "/retarget"))
        << "the retarget binary is missing from " << testing::BinDir();
    ASSERT_EQ(generate_run_->exit_code, 0) << generate_run_->output;
  }
  static std::string Clip(const std::string& preset, const std::string& kind) {
    return *generated_ + "/" + preset + "/" + kind + ".bvh";
  }

  static std::string* generated_;
  static RunResult* generate_run_;
  std::string dir_ = testing::MakeTempDir();
};

std::string* RetargetCliTest::generated_ = nullptr;
RunResult* RetargetCliTest::generate_run_ = nullptr;

TEST_F(RetargetCliTest, GenerateWrites25Clips) {
  EXPECT_EQ(CountFiles(*generated_, ".bvh"), 25);
  EXPECT_THAT(generate_run_->output, HasSubstr("wrote 25 procedural clips (40 frames"));
  EXPECT_TRUE(fs::is_regular_file(Clip("child", "jump")));
}

TEST_F(RetargetCliTest, SelfCopyEvaluatesToZero) {
  const std::string out = dir_ + "/pred/walk.bvh";
  const RunResult apply = Retarget({"apply", "--method", "copy", "--source", Clip("average", "walk"), "--target",
                                    Clip("average", "walk"), "--out", out});
  ASSERT_EQ(apply.exit_code, 0) << apply.output;
  EXPECT_THAT(apply.output, HasSubstr("wrote " + out + ": 40 frames at 30 fps, 22 joints"));

  const RunResult eval =
      Retarget({"eval", "--pred", out, "--truth", Clip("average", "walk"), "--json"});
  ASSERT_EQ(eval.exit_code, 0) << eval.output;
  const nlohmann::json json = EvalJson(eval);
  ASSERT_TRUE(json.contains("global_mse")) << eval.output;
  EXPECT_LT(json["global_mse"][0].get<double>(), 1e-6);
  EXPECT_LT(json["local_mse"][0].get<double>(), 1e-6);
  EXPECT_EQ(json["pairs"].get<int>(), 1);
  EXPECT_GT(json["windows"].get<int>(), 0);

  // The table form prints the same numbers.
  const RunResult table = Retarget({"eval", "--pred", out, "--truth", Clip("average", "walk")});
  ASSERT_EQ(table.exit_code, 0) << table.output;
  EXPECT_THAT(table.output, AllOf(HasSubstr("pairs scored: 1 (skipped 0)"), HasSubstr("global MSE"),
                                  HasSubstr("LeftToeBase")));
}

TEST_F(RetargetCliTest, EvalMatchesFoldersByNameAndWarnsOnUnmatched) {
  const std::string pred = dir_ + "/pred";
  for (const std::string kind : {"walk", "squat"}) {
    const RunResult apply = Retarget({"apply", "--method", "copy", "--source", Clip("tall", kind), "--target",
                                      Clip("tall", "walk"), "--out", pred + "/" + kind + ".bvh"});
    ASSERT_EQ(apply.exit_code, 0) << apply.output;
  }
  fs::copy_file(Clip("tall", "walk"), pred + "/moonwalk.bvh");
  const RunResult eval =
      Retarget({"eval", "--pred", pred, "--truth", *generated_ + "/tall", "--json"});
  ASSERT_EQ(eval.exit_code, 0) << eval.output;
  EXPECT_THAT(eval.output,
              AllOf(HasSubstr("warning"), HasSubstr("moonwalk.bvh"), HasSubstr("no ground truth")));
  const nlohmann::json json = EvalJson(eval);
  EXPECT_EQ(json["pairs"].get<int>(), 2);
  EXPECT_LT(json["global_mse"][0].get<double>(), 1e-6);
}

TEST_F(RetargetCliTest, EvalSkipsPairsWithDifferentFrameCounts) {
  const std::string short_dir = dir_ + "/short";
  const RunResult generate = Retarget({"generate", "--out", short_dir, "--frames", "12"});
  ASSERT_EQ(generate.exit_code, 0) << generate.output;
  const std::string pred = dir_ + "/pred";
  fs::create_directories(pred);
  fs::copy_file(Clip("average", "walk"), pred + "/walk.bvh");
  fs::copy_file(short_dir + "/average/squat.bvh", pred + "/squat.bvh");

  const RunResult eval =
      Retarget({"eval", "--pred", pred, "--truth", *generated_ + "/average", "--json"});
  ASSERT_EQ(eval.exit_code, 0) << eval.output;
  EXPECT_THAT(eval.output,
              AllOf(HasSubstr("warning"), HasSubstr("squat.bvh has 12 frames"), HasSubstr("40")));
  const nlohmann::json json = EvalJson(eval);
  EXPECT_EQ(json["pairs"].get<int>(), 1);
  ASSERT_EQ(json["skipped"].size(), 1u);
  EXPECT_THAT(json["skipped"][0].get<std::string>(), HasSubstr("squat.bvh"));

  // With nothing left to score it fails.
  const RunResult none = Retarget(
      {"eval", "--pred", short_dir + "/average/squat.bvh", "--truth", Clip("average", "squat")});
  EXPECT_NE(none.exit_code, 0);
  EXPECT_THAT(none.output, HasSubstr("no pair could be scored"));

  // --trim scores the frames both have, and says so.
  const RunResult trimmed = Retarget({"eval", "--pred", Clip("average", "walk"), "--truth",
                                      short_dir + "/average/walk.bvh", "--trim", "--json"});
  ASSERT_EQ(trimmed.exit_code, 0) << trimmed.output;
  EXPECT_THAT(trimmed.output, HasSubstr("the first 12 are scored (--trim)"));
  EXPECT_EQ(EvalJson(trimmed)["pairs"].get<int>(), 1);
}

// Inspect prints the body ratios a model's trust region compares.
TEST_F(RetargetCliTest, InspectPrintsTheBodyRatios) {
  const RunResult inspect = Retarget({"inspect", Clip("short_legs", "jump")});
  ASSERT_EQ(inspect.exit_code, 0) << inspect.output;
  EXPECT_THAT(inspect.output, AllOf(HasSubstr("body ratios (over the hip height above the feet): leg "),
                                    HasSubstr(" hip_width ")));
}

// --positions prints world joint positions per frame, for scripts: CSV rows
// and the same numbers as JSON; the head stands above the feet; a bad format
// is an error naming the flag.
TEST_F(RetargetCliTest, InspectPrintsWorldPositions) {
  const RunResult csv = Retarget({"inspect", Clip("short_legs", "jump"), "--positions", "csv"});
  ASSERT_EQ(csv.exit_code, 0) << csv.output;
  EXPECT_EQ(csv.output.rfind("frame,joint,x,y,z\n", 0), 0u);
  EXPECT_EQ(std::count(csv.output.begin(), csv.output.end(), '\n'), 1 + 40 * 22);
  const RunResult json = Retarget({"inspect", Clip("short_legs", "jump"), "--positions", "json"});
  ASSERT_EQ(json.exit_code, 0) << json.output;
  const nlohmann::json parsed = nlohmann::json::parse(json.output);
  ASSERT_EQ(parsed["frames"].size(), 40u);
  ASSERT_EQ(parsed["joints"].size(), 22u);
  const auto& names = parsed["joints"];
  const size_t head = std::find(names.begin(), names.end(), "Head") - names.begin();
  const size_t foot = std::find(names.begin(), names.end(), "LeftFoot") - names.begin();
  ASSERT_LT(head, names.size());
  ASSERT_LT(foot, names.size());
  for (const nlohmann::json& frame : parsed["frames"]) {
    EXPECT_GT(frame[head][1].get<double>(), frame[foot][1].get<double>() + 50.0);
  }
  const RunResult bad = Retarget({"inspect", Clip("short_legs", "jump"), "--positions", "xml"});
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_THAT(bad.output, HasSubstr("--positions expects csv or json"));
}

// Folder apply and eval show "k / n done, ETA" on a terminal (here a pseudo-
// terminal from script(1)) and nothing extra when piped.
TEST_F(RetargetCliTest, FolderModesShowProgressOnlyOnATerminal) {
  const std::string out = dir_ + "/out";
  const RunResult piped = Retarget({"apply", "--method", "copy", "--source", *generated_ + "/average",
                                    "--target", Clip("tall", "walk"), "--out", out});
  ASSERT_EQ(piped.exit_code, 0) << piped.output;
  EXPECT_THAT(piped.output, ::testing::Not(HasSubstr(" done")));
  if (std::system("command -v script > /dev/null 2>&1") != 0) GTEST_SKIP() << "no script(1)";
  const std::string bin = testing::BinDir() + "/retarget";
  for (const std::string& command :
       {bin + " apply --method copy --source " + *generated_ + "/average --target " +
            Clip("tall", "walk") + " --out " + out,
        bin + " eval --pred " + out + " --truth " + *generated_ + "/tall"}) {
    // script(1) gives the command a terminal and copies what it draws to our pipe.
    FILE* pipe = popen(("script -qec '" + command + "' /dev/null 2>&1").c_str(), "r");
    ASSERT_NE(pipe, nullptr);
    std::string log;
    char buffer[4096];
    for (size_t n; (n = fread(buffer, 1, sizeof(buffer), pipe)) > 0;) log.append(buffer, n);
    const int status = pclose(pipe);
    ASSERT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << log;
    EXPECT_THAT(log, AllOf(HasSubstr(" / 5 done"), HasSubstr("ETA"))) << command;
  }
}

// eval says what its lengths are in; --unit m scales BVH (taken as cm) by
// 0.01: MSEs by 1e-4, skate by 0.01, the normalised error not at all.
TEST_F(RetargetCliTest, EvalSaysItsUnitsAndConverts) {
  const RunResult table =
      Retarget({"eval", "--pred", Clip("average", "walk"), "--truth", Clip("average", "walk")});
  ASSERT_EQ(table.exit_code, 0) << table.output;
  EXPECT_THAT(table.output, HasSubstr("lengths in the BVH files' own (cm for Mixamo data"));
  const std::string out = dir_ + "/walk_on_tall.bvh";
  ASSERT_EQ(Retarget({"apply", "--method", "copy", "--source", Clip("average", "walk"), "--target",
                      Clip("tall", "walk"), "--out", out})
                .exit_code,
            0);
  const nlohmann::json file = EvalJson(Retarget({"eval", "--pred", out, "--truth", Clip("tall", "walk"), "--json"}));
  const nlohmann::json metres =
      EvalJson(Retarget({"eval", "--pred", out, "--truth", Clip("tall", "walk"), "--json", "--unit", "m"}));
  EXPECT_EQ(file["unit"], "bvh");
  EXPECT_EQ(metres["unit"], "m");
  ASSERT_GT(file["global_mse"][0].get<double>(), 0.0);
  EXPECT_NEAR(metres["global_mse"][0].get<double>(), 1e-4 * file["global_mse"][0].get<double>(),
              1e-12 * file["global_mse"][0].get<double>());
  EXPECT_NEAR(metres["skate"][0].get<double>(), 0.01 * file["skate"][0].get<double>(), 1e-12);
  EXPECT_EQ(metres["norm"][0].get<double>(), file["norm"][0].get<double>());
  const RunResult bad =
      Retarget({"eval", "--pred", out, "--truth", Clip("tall", "walk"), "--unit", "inch"});
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_THAT(bad.output, HasSubstr("--unit expects file, cm or m"));
}

// Bad values of the flags this change added get errors naming the flag.
TEST_F(RetargetCliTest, ContactsAndPreviewFlagsRefuseBadValues) {
  const RunResult contacts = Retarget({"apply", "--method", "copy", "--source", Clip("average", "walk"),
                                       "--target", Clip("tall", "walk"), "--out", dir_ + "/o.bvh",
                                       "--contacts", "maybe"});
  EXPECT_EQ(contacts.exit_code, 2);
  EXPECT_THAT(contacts.output, HasSubstr("--contacts expects on or off, got 'maybe'"));
  EXPECT_FALSE(fs::exists(dir_ + "/o.bvh"));
#ifdef RETARGET_HAVE_PREVIEW
  const RunResult frames = Retarget({"preview", "--out", dir_ + "/p.png", "--source",
                                     Clip("average", "walk"), "--frames", "1,x"});
  EXPECT_EQ(frames.exit_code, 2);
  EXPECT_THAT(frames.output, HasSubstr("--frames expects a count or a list a,b,c, got '1,x'"));
  const RunResult none = Retarget({"preview", "--out", dir_ + "/p.png"});
  EXPECT_EQ(none.exit_code, 2);
  EXPECT_THAT(none.output, HasSubstr("at least one of --source, --result, --truth"));
  // Checked before any log is read: the logs need not exist.
  const RunResult labels = Retarget({"curves", "--log", dir_ + "/a.jsonl," + dir_ + "/b.jsonl",
                                     "--labels", "only-one", "--out", dir_ + "/c.png"});
  EXPECT_EQ(labels.exit_code, 2);
  EXPECT_THAT(labels.output, HasSubstr("--labels names 1 runs but --log has 2"));
  EXPECT_FALSE(fs::exists(dir_ + "/c.png"));
#endif
}

TEST_F(RetargetCliTest, EvalMixingFileAndFolderIsAnError) {
  const RunResult eval =
      Retarget({"eval", "--pred", Clip("average", "walk"), "--truth", *generated_ + "/average"});
  EXPECT_EQ(eval.exit_code, 2);
  EXPECT_THAT(eval.output, HasSubstr("both be files or both be folders"));
}

TEST_F(RetargetCliTest, InspectPrintsTheMapping) {
  const RunResult inspect = Retarget({"inspect", Clip("short_legs", "jump")});
  ASSERT_EQ(inspect.exit_code, 0) << inspect.output;
  EXPECT_THAT(inspect.output,
              AllOf(HasSubstr("frames: 40"), HasSubstr("joints: 22"),
                    HasSubstr("mapping to canonical joints:"), ContainsRegex("Hips +<- Hips"),
                    ContainsRegex("RightToeBase +<- RightToeBase")));
}

TEST_F(RetargetCliTest, NoArgumentsPrintsUsage) {
  const RunResult run = Retarget({});
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_THAT(run.output, AllOf(HasSubstr("usage: retarget COMMAND"), HasSubstr("apply"),
                                HasSubstr("eval"), HasSubstr("inspect"), HasSubstr("generate")));
  const RunResult help = Retarget({"--help"});
  EXPECT_EQ(help.exit_code, 0);
  EXPECT_THAT(help.output, HasSubstr("usage: retarget COMMAND"));
}

TEST_F(RetargetCliTest, UnknownCommand) {
  const RunResult run = Retarget({"frobnicate"});
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_THAT(run.output, AllOf(HasSubstr("unknown command 'frobnicate'"), HasSubstr("usage:")));
}

TEST_F(RetargetCliTest, UnknownFlag) {
  const RunResult run = Retarget({"apply", "--method", "copy", "--sorce", "a.bvh"});
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_THAT(run.output, AllOf(HasSubstr("retarget apply: error: unknown flag --sorce"),
                                HasSubstr("--source")));
}

TEST_F(RetargetCliTest, MissingSource) {
  const RunResult run = Retarget({"apply", "--method", "copy", "--target", Clip("average", "walk"), "--out", "x.bvh"});
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_THAT(run.output, HasSubstr("missing required flag --source"));
}

TEST_F(RetargetCliTest, BadNumber) {
  const RunResult run = Retarget({"generate", "--out", dir_, "--frames", "many"});
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_THAT(run.output, HasSubstr("--frames expects an integer, got 'many'"));
  const RunResult fps = Retarget({"apply", "--method", "copy", "--source", Clip("average", "walk"), "--target",
                                  Clip("average", "walk"), "--out", dir_ + "/o.bvh", "--fps", "0"});
  EXPECT_EQ(fps.exit_code, 2);
  EXPECT_THAT(fps.output, HasSubstr("--fps must be positive"));
  const RunResult eval_fps = Retarget({"eval", "--pred", Clip("average", "walk"), "--truth",
                                       Clip("average", "walk"), "--fps", "-1"});
  EXPECT_EQ(eval_fps.exit_code, 2);
  EXPECT_THAT(eval_fps.output, HasSubstr("retarget eval: error: --fps must be positive"));
  const RunResult inspect_fps = Retarget({"inspect", Clip("average", "walk"), "--fps=0"});
  EXPECT_EQ(inspect_fps.exit_code, 2);
  EXPECT_THAT(inspect_fps.output, HasSubstr("retarget inspect: error: --fps must be positive"));
  const RunResult frames = Retarget({"generate", "--out", dir_, "--frames", "0"});
  EXPECT_EQ(frames.exit_code, 2);
  EXPECT_THAT(frames.output, HasSubstr("--frames must be at least 1"));
  const RunResult generate_fps = Retarget({"generate", "--out", dir_, "--fps", "0"});
  EXPECT_EQ(generate_fps.exit_code, 2);
  EXPECT_THAT(generate_fps.output, HasSubstr("retarget generate: error: --fps must be positive"));
}

// A folder of clips in one call (the tool loads a model once for all): every
// good file is written, a bad one is named and fails the run.
TEST_F(RetargetCliTest, ApplyToAFolderWritesEveryFileAndNamesTheBadOne) {
  const std::string in = dir_ + "/batch_in", out = dir_ + "/batch_out";
  fs::create_directories(in);
  for (const char* kind : {"walk", "jump"}) {
    fs::copy_file(Clip("child", kind), in + "/" + kind + ".bvh");
  }
  const RunResult ok = Retarget({"apply", "--method", "copy", "--source", in, "--target",
                                 Clip("tall", "walk"), "--out", out});
  ASSERT_EQ(ok.exit_code, 0) << ok.output;
  EXPECT_EQ(CountFiles(out, ".bvh"), 2);
  std::ofstream(in + "/broken.bvh") << "HIERARCHY\nROOT Hips\n{\n";
  const RunResult bad = Retarget({"apply", "--method", "copy", "--source", in, "--target",
                                  Clip("tall", "walk"), "--out", out + "2"});
  EXPECT_NE(bad.exit_code, 0);
  EXPECT_THAT(bad.output, HasSubstr("broken.bvh"));
  EXPECT_THAT(bad.output, HasSubstr("1 of 3 files failed"));
  EXPECT_EQ(CountFiles(out + "2", ".bvh"), 2);
}

// Without --model the default model is used; when it is missing, a plain
// apply says so and copies, an explicit --method model is an error naming it.
TEST_F(RetargetCliTest, MissingDefaultModelFallsBackToCopyOrIsNamed) {
  const std::string missing = dir_ + "/no-such-model";
  setenv("RETARGET_DEFAULT_MODEL", missing.c_str(), 1);
  const RunResult plain = Retarget({"apply", "--source", Clip("average", "walk"), "--target",
                                    Clip("tall", "walk"), "--out", dir_ + "/fallback.bvh"});
  const RunResult model = Retarget({"apply", "--method", "model", "--source",
                                    Clip("average", "walk"), "--target", Clip("tall", "walk"),
                                    "--out", dir_ + "/model.bvh"});
  unsetenv("RETARGET_DEFAULT_MODEL");
  EXPECT_EQ(plain.exit_code, 0) << plain.output;
  EXPECT_THAT(plain.output, HasSubstr("no default model at '" + missing + "'; using the copy"));
  EXPECT_TRUE(fs::is_regular_file(dir_ + "/fallback.bvh"));
  EXPECT_NE(model.exit_code, 0);
  EXPECT_THAT(model.output, HasSubstr(missing));
  EXPECT_FALSE(fs::exists(dir_ + "/model.bvh"));
}

TEST_F(RetargetCliTest, FlagWithoutValueBeforeAnotherFlag) {
  const RunResult run = Retarget({"apply", "--source", Clip("average", "walk"), "--target",
                                  Clip("average", "walk"), "--out", "--method", "copy"});
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_THAT(run.output, HasSubstr("--out needs a value"));
}

TEST_F(RetargetCliTest, OutputWithoutExtension) {
  const RunResult run = Retarget({"apply", "--method", "copy", "--source", Clip("average", "walk"), "--target",
                                  Clip("average", "walk"), "--out", dir_ + "/result/"});
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_THAT(run.output, HasSubstr("no file extension (expected .bvh, .glb or .gltf)"));
}

TEST_F(RetargetCliTest, NonexistentFile) {
  const std::string missing = dir_ + "/nope.bvh";
  const RunResult apply = Retarget({"apply", "--method", "copy", "--source", missing, "--target",
                                    Clip("average", "walk"), "--out", dir_ + "/o.bvh"});
  EXPECT_EQ(apply.exit_code, 1);
  EXPECT_THAT(apply.output, AllOf(HasSubstr(missing), HasSubstr("does not exist")));
  const RunResult inspect = Retarget({"inspect", missing});
  EXPECT_NE(inspect.exit_code, 0);
  EXPECT_THAT(inspect.output, HasSubstr(missing));
  const RunResult eval = Retarget({"eval", "--pred", missing, "--truth", Clip("average", "walk")});
  EXPECT_NE(eval.exit_code, 0);
  EXPECT_THAT(eval.output, AllOf(HasSubstr(missing), HasSubstr("does not exist")));
}

TEST_F(RetargetCliTest, GarbageBvhGivesFileAndLine) {
  const std::string garbage = dir_ + "/garbage.bvh";
  {
    std::ofstream out(garbage);
    out << "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 zero 0\n}\n";
  }
  const RunResult inspect = Retarget({"inspect", garbage});
  EXPECT_EQ(inspect.exit_code, 2);
  EXPECT_THAT(inspect.output, ContainsRegex(garbage + ":[0-9]+: "));
  const RunResult apply = Retarget({"apply", "--method", "copy", "--source", garbage, "--target",
                                    Clip("average", "walk"), "--out", dir_ + "/o.bvh"});
  EXPECT_EQ(apply.exit_code, 2);
  EXPECT_THAT(apply.output, ContainsRegex(garbage + ":[0-9]+: "));
  EXPECT_FALSE(fs::exists(dir_ + "/o.bvh"));
}

TEST_F(RetargetCliTest, InspectNeedsOneFile) {
  const RunResult run = Retarget({"inspect"});
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_THAT(run.output, HasSubstr("inspect takes exactly one FILE"));
}

// Real data: Aj's Running onto the three.js X Bot (a glTF character), then
// back onto Aj's rest skeleton, scored against the original.
TEST_F(RetargetCliTest, RealDataRoundTripThroughGltfCharacter) {
  REQUIRE_SHARED_DATA();
  REQUIRE_UNPACKED_DATA();
  const std::string running = testing::UnpackedDataDir() + "/mixamo/Aj/Running.bvh";
  const std::string aj_rest = testing::UnpackedDataDir() + "/mixamo/rest/Aj.bvh";
  const std::string xbot = testing::SharedDataDir() + "/gltf/Xbot-threejs.glb";
  const std::string on_xbot = dir_ + "/running_on_xbot.glb";
  const RunResult forward =
      Retarget({"apply", "--method", "copy", "--source", running, "--target", xbot, "--out", on_xbot});
  ASSERT_EQ(forward.exit_code, 0) << forward.output;

  const RunResult listed = Retarget({"inspect", on_xbot});
  ASSERT_EQ(listed.exit_code, 0) << listed.output;
  EXPECT_THAT(listed.output, AllOf(HasSubstr("retargeted"), HasSubstr("mapping to canonical")));

  const std::string back = dir_ + "/back/Running.bvh";
  const RunResult backward =
      Retarget({"apply", "--method", "copy", "--source", on_xbot, "--source-animation", "retargeted", "--fps",
                "59.9988", "--target", aj_rest, "--out", back});
  ASSERT_EQ(backward.exit_code, 0) << backward.output;

  const RunResult eval = Retarget({"eval", "--pred", back, "--truth", running, "--json"});
  ASSERT_EQ(eval.exit_code, 0) << eval.output;
  const nlohmann::json json = EvalJson(eval);
  ASSERT_TRUE(json.contains("global_mse")) << eval.output;
  EXPECT_LT(json["global_mse"][0].get<double>(), 1e-4) << eval.output;
}

TEST_F(RetargetCliTest, RealDataFoxTargetIsRefused) {
  REQUIRE_SHARED_DATA();
  const std::string fox = testing::SharedDataDir() + "/gltf/Fox.glb";
  const std::string out = dir_ + "/fox.glb";
  const RunResult run =
      Retarget({"apply", "--method", "copy", "--source", Clip("average", "walk"), "--target", fox, "--out", out});
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_THAT(run.output, AllOf(HasSubstr("target file '" + fox + "'"), HasSubstr("missing"),
                                HasSubstr("--target-joint-map"), Not(HasSubstr("--joint-map "))));
  EXPECT_FALSE(fs::exists(out));
}

// X Bot onto Y Bot written as BVH: Y Bot's rest scales (1 within float
// rounding) are baked into the offsets, and the BVH scores as the glTF result.
TEST_F(RetargetCliTest, RealDataGltfRigWithRestScalesExportsToBvh) {
  REQUIRE_SHARED_DATA();
  const std::string dir = testing::SharedDataDir() + "/gltf/xbot-ybot-dance";
  double global[2] = {0.0, 0.0};
  int i = 0;
  for (const std::string& out : {dir_ + "/dance.bvh", dir_ + "/dance.glb"}) {
    const RunResult run = Retarget({"apply", "--method", "copy", "--source", dir + "/Xbot.glb",
                                    "--source-animation", "dance", "--target", dir + "/Ybot.glb",
                                    "--out", out});
    ASSERT_EQ(run.exit_code, 0) << run.output;
    std::vector<std::string> eval = {"eval", "--pred", out, "--truth", dir + "/Ybot.glb",
                                     "--truth-animation", "dance", "--trim", "--json"};
    if (out.back() == 'b') eval.insert(eval.end(), {"--pred-animation", "retargeted"});
    const RunResult scored = testing::RunBinary("retarget", eval);
    ASSERT_EQ(scored.exit_code, 0) << scored.output;
    global[i++] = EvalJson(scored)["global_mse"][0].get<double>();
  }
  EXPECT_GT(global[1], 0.0);
  EXPECT_NEAR(global[0], global[1], 1e-3 * global[1]);
}

}  // namespace
}  // namespace retarget
