// `retarget`: the offline tool. Subcommands: apply, eval, inspect, generate.
#include <cstdio>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"
#include "model/tools/commands.h"

namespace {

constexpr char kUsage[] =
    "usage: retarget COMMAND [flags]\n"
    "\n"
    "commands:\n"
    "  apply    --source IN --target REF --out OUT [--method model|copy]\n"
    "           [--model MODELS_DIR/NAME[/VERSION]] [--device auto|cpu|cuda[:N]]\n"
    "           [--precision fp32|bf16|auto (default fp32)]\n"
    "           (no --model: the default model, $RETARGET_DEFAULT_MODEL or models/default)\n"
    "           IN may be a folder: every .bvh/.glb/.gltf in it goes to OUT/<name>\n"
    "           [--source-joint-map F.json] [--target-joint-map F.json]\n"
    "           [--fps N] [--source-skin S] [--source-animation A] [--target-skin S]\n"
    "           [--contacts on|off (default on)]: plant the feet while the source's are\n"
    "           on the ground (any method)\n"
    "           retarget IN's motion onto REF's skeleton (REF's motion is ignored);\n"
    "           IN/REF/OUT are .bvh, .glb or .gltf\n"
    "  eval     --pred P --truth T [--json] [--fps N] [--pred-animation A] [--truth-animation A]\n"
    "           [--trim] [--unit file|cm|m]\n"
    "           score predictions against ground truth (files, or folders matched\n"
    "           by file name): local/global MSE, normalised error, foot skate,\n"
    "           contact slide, foot penetration; --unit cm converts glTF metres\n"
    "           (BVH is taken as cm)\n"
    "  inspect  FILE [--fps N] [--skin S] [--animation A] [--joint-map F.json]\n"
    "           [--positions csv|json]\n"
    "           joints, mapping to the 22 canonical joints, fps, frames, clips;\n"
    "           --positions: every joint's world position per frame instead\n"
    "  generate --out DIR [--frames N] [--fps N]\n"
    "           write procedural humanoids and motions as BVH (DIR/<character>/<motion>.bvh)\n"
    "  preview  --out OUT.png [--source IN] [--result R] [--truth T] [--frames N|a,b,c]\n"
    "           [--fps N] [--source-animation A] [--result-animation A] [--truth-animation A]\n"
    "           stick figures of each clip (front and side views, floor, feet in contact\n"
    "           in red) at N evenly spaced frames (default 6); with --result and --truth,\n"
    "           per-joint error bars and the error over time\n"
    "  chart    --spec S.json --out OUT.png\n"
    "           grouped bars from {\"title\", \"series\": [...], \"groups\": [{\"label\",\n"
    "           \"values\": [...]}], \"reference\", \"log_scale\"} (the docs' pictures)\n"
    "  curves   --log A/train_log.jsonl[,B/train_log.jsonl...] [--labels a,b] [--title T]\n"
    "           --out OUT.png\n"
    "           learning curves: loss terms and validation position MSE against the step\n"
    "           (several logs: their totals and validation errors side by side)\n";

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2 || std::string(argv[1]) == "--help" || std::string(argv[1]) == "-h" ||
      std::string(argv[1]) == "help") {
    std::fputs(kUsage, argc < 2 ? stderr : stdout);
    return argc < 2 ? 2 : 0;
  }
  const std::string command = argv[1];
  const std::vector<std::string> args(argv + 2, argv + argc);
  absl::Status status;
  if (command == "apply") {
    status = retarget::RunApplyCommand(args);
  } else if (command == "eval") {
    status = retarget::RunEvalCommand(args);
  } else if (command == "inspect") {
    status = retarget::RunInspectCommand(args);
  } else if (command == "generate") {
    status = retarget::RunGenerateCommand(args);
  } else if (command == "preview" || command == "chart" || command == "curves") {
#ifdef RETARGET_HAVE_PREVIEW
    status = command == "preview" ? retarget::RunPreviewCommand(args)
             : command == "chart" ? retarget::RunChartCommand(args)
                                  : retarget::RunCurvesCommand(args);
#else
    status = absl::FailedPreconditionError(absl::StrCat(
        command, " is not in this build: Cairo was not found (apt install libcairo2-dev, rebuild)"));
#endif
  } else {
    std::fprintf(stderr, "retarget: unknown command '%s'\n\n%s", command.c_str(), kUsage);
    return 2;
  }
  if (!status.ok()) {
    std::fprintf(stderr, "retarget %s: error: %s\n", command.c_str(),
                 std::string(status.message()).c_str());
    return status.code() == absl::StatusCode::kInvalidArgument ? 2 : 1;
  }
  return 0;
}
