#include "client/client_command.h"

#include <cstdio>
#include <optional>
#include <set>
#include <string>

#include "absl/strings/str_format.h"
#include "client/load_generator.h"
#include "client/retarget_client.h"
#include "model/core/motion_io.h"
#include "model/core/status_macros.h"
#include "model/tools/command_line.h"

namespace retarget {

const char kClientUsage[] =
    "usage: retarget-client --server ADDR [--token-file F] [--tls-ca PEM]\n"
    "                       [--connect-timeout S] [--timeout S] COMMAND [flags]\n"
    "\n"
    "commands:\n"
    "  models   list the server's models and their versions\n"
    "  health   check the server (grpc.health.v1, else ListModels); exit 0 when serving\n"
    "  clip     --model M --source IN --target REF --out OUT [--version V] [--fps N]\n"
    "           [--contacts on|off (default: the server's, off)]\n"
    "           [--source-joint-map F.json] [--target-joint-map F.json]\n"
    "           retarget a whole clip in one call; OUT has REF's full hierarchy;\n"
    "           --contacts on plants the feet while IN's are on the ground\n"
    "  stream   --model M --source IN --target REF [--out OUT] [--version V] [--fps N]\n"
    "           [--streams N [--connections C | --stage]] [--late-periods K]\n"
    "           [--contacts on|off]\n"
    "           [--queue-policy skip-late|answer-all (default: the server's)]\n"
    "           send IN's frames paced at --fps (default: IN's rate) like a live capture\n"
    "           and report frames, late/missing/dropped and latency p50/p95/p99;\n"
    "           --streams N runs N streams at once, each on its own connection, or\n"
    "           over C connections (1: a stage sending every performer from one\n"
    "           machine; a load generator; stream 0 writes OUT), or with --stage as\n"
    "           the N performers of one StreamStage call (every performer's frame of a\n"
    "           tick in one message, their answers in one). A frame answered more than\n"
    "           K (default 3) frame periods after its capture time is late;\n"
    "           a server that falls behind skips frames that waited too long\n"
    "           (skip-late; OUT holds the answer before each); answer-all asks for\n"
    "           every frame however late; dropped = late + skipped + never answered\n"
    "\n"
    "IN/REF/OUT are .bvh, .glb or .gltf (glTF input is sampled at --fps, default 30\n"
    "for clip). --token-file sends 'authorization: Bearer <token>'; --tls-ca uses TLS\n"
    "with that root certificate. --connect-timeout (default 5 s) bounds connecting,\n"
    "--timeout (default 300 s) each call.\n";

namespace {

const std::set<std::string> kGlobalFlags = {"server", "token-file", "tls-ca", "connect-timeout",
                                            "timeout"};

struct Parsed {
  std::string command;
  CommandLine flags;
};

absl::StatusOr<Parsed> Parse(const std::vector<std::string>& args) {
  // The command is the first word that is neither a flag nor a global flag's value.
  std::vector<std::string> rest;
  Parsed parsed;
  for (size_t i = 0; i < args.size(); ++i) {
    const std::string& arg = args[i];
    if (parsed.command.empty() && arg.rfind("--", 0) != 0) {
      parsed.command = arg;
      continue;
    }
    rest.push_back(arg);
    if (parsed.command.empty() && arg.rfind("--", 0) == 0 && arg.find('=') == std::string::npos &&
        kGlobalFlags.count(arg.substr(2)) && i + 1 < args.size()) {
      rest.push_back(args[++i]);
    }
  }
  if (parsed.command.empty()) return absl::InvalidArgumentError("no command given");
  FlagSpec spec;
  spec.value_flags = kGlobalFlags;
  spec.required = {"server"};
  if (parsed.command == "clip" || parsed.command == "stream") {
    spec.value_flags.insert({"model", "source", "target", "out", "version", "fps", "contacts",
                             "source-joint-map", "target-joint-map"});
    spec.required.insert({"model", "source", "target"});
    if (parsed.command == "clip") spec.required.insert("out");
    if (parsed.command == "stream") {
      spec.value_flags.insert({"streams", "connections", "late-periods", "queue-policy"});
      spec.switch_flags.insert("stage");
    }
  } else if (parsed.command != "models" && parsed.command != "health") {
    return absl::InvalidArgumentError(absl::StrFormat("unknown command '%s'", parsed.command));
  }
  ASSIGN_OR_RETURN(parsed.flags, ParseCommandLine(rest, spec));
  if (!parsed.flags.positional.empty()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("unexpected argument '%s'", parsed.flags.positional.front()));
  }
  return parsed;
}

absl::StatusOr<ClientOptions> MakeClientOptions(const CommandLine& flags) {
  ClientOptions options;
  options.address = flags.Get("server");
  if (options.address.empty()) return absl::InvalidArgumentError("--server is empty");
  ASSIGN_OR_RETURN(options.connect_timeout_s, flags.GetDouble("connect-timeout", 5.0));
  ASSIGN_OR_RETURN(options.rpc_timeout_s, flags.GetDouble("timeout", 300.0));
  if (!(options.connect_timeout_s > 0) || !(options.rpc_timeout_s > 0)) {
    return absl::InvalidArgumentError("--connect-timeout and --timeout must be positive");
  }
  if (flags.Has("token-file")) {
    ASSIGN_OR_RETURN(options.token, ReadTokenFile(flags.Get("token-file")));
  }
  if (flags.Has("tls-ca")) {
    auto pem = ReadPemFile(flags.Get("tls-ca"));
    if (!pem.ok()) return absl::InvalidArgumentError(pem.status().message());
    options.tls_ca_pem = *pem;
  }
  return options;
}

const char* StateName(v1::ModelVersion::State state) {
  switch (state) {
    case v1::ModelVersion::LOADING:
      return "LOADING";
    case v1::ModelVersion::READY:
      return "READY";
    case v1::ModelVersion::FAILED:
      return "FAILED";
    default:
      return "UNSPECIFIED";
  }
}

absl::Status RunModels(RetargetClient& client) {
  ASSIGN_OR_RETURN(const v1::ListModelsResponse models, client.Models());
  if (models.models_size() == 0) std::printf("no models on %s\n", client.options().address.c_str());
  for (const v1::ModelInfo& model : models.models()) {
    std::printf("%s\n", model.name().c_str());
    for (const v1::ModelVersion& v : model.versions()) {
      std::printf("  version %lld  %-8s %s -> %s  device %s  step %lld%s%s\n",
                  static_cast<long long>(v.version()), StateName(v.state()),
                  v.source_skeleton().c_str(), v.target_skeleton().c_str(), v.device().c_str(),
                  static_cast<long long>(v.training_step()),
                  v.failure_reason().empty() ? "" : "  failure: ", v.failure_reason().c_str());
    }
  }
  return absl::OkStatus();
}

absl::Status RunHealth(RetargetClient& client) {
  ASSIGN_OR_RETURN(const HealthReport report, client.Health());
  std::printf("%s: %s (checked with %s)", client.options().address.c_str(), report.status.c_str(),
              report.checked_with.c_str());
  if (report.models >= 0) {
    std::printf("; %d models, %d ready versions", report.models, report.ready_versions);
  }
  std::printf("\n");
  if (!report.serving) {
    return absl::UnavailableError(
        absl::StrFormat("%s is %s", client.options().address, report.status));
  }
  return absl::OkStatus();
}

struct Inputs {
  Animation source;
  Animation target;
  SessionSpec spec;
};

absl::StatusOr<Inputs> ReadInputs(const CommandLine& flags, double fps) {
  Inputs inputs;
  MotionReadOptions read;
  read.gltf.fps = fps;
  ASSIGN_OR_RETURN(inputs.source, ReadMotionFile(flags.Get("source"), read));
  ASSIGN_OR_RETURN(inputs.target, ReadMotionFile(flags.Get("target"), read));
  inputs.spec.model = flags.Get("model");
  ASSIGN_OR_RETURN(const int version, flags.GetInt("version", 0));
  if (version < 0) return absl::InvalidArgumentError("--version must be >= 0 (0 = newest)");
  inputs.spec.version = version;
  if (flags.Has("source-joint-map")) {
    ASSIGN_OR_RETURN(inputs.spec.source_joint_map, ReadUserJointMap(flags.Get("source-joint-map")));
  }
  if (flags.Has("target-joint-map")) {
    ASSIGN_OR_RETURN(inputs.spec.target_joint_map, ReadUserJointMap(flags.Get("target-joint-map")));
  }
  if (flags.Has("contacts")) {
    ASSIGN_OR_RETURN(const bool plant, flags.GetOnOff("contacts", false));
    inputs.spec.plant_feet = plant;
  }
  inputs.spec.source = inputs.source.skeleton;
  inputs.spec.target = inputs.target.skeleton;
  ASSIGN_OR_RETURN(const int source_frame, flags.GetInt("source-reference-frame", -1));
  ASSIGN_OR_RETURN(const int target_frame, flags.GetInt("target-reference-frame", -1));
  ReferencePosesOf(inputs.source.motion, &inputs.target.motion, source_frame, target_frame,
                   &inputs.spec);
  return inputs;
}

absl::Status WriteResult(const RetargetResult& result, const Inputs& inputs,
                         const std::string& out) {
  Animation animation;
  animation.skeleton = inputs.target.skeleton;  // REF's full hierarchy, channels included
  animation.motion = result.motion;
  animation.source = "retarget-client:" + inputs.source.source;
  RETURN_IF_ERROR(WriteMotionFile(animation, out, inputs.target.source));
  std::printf("wrote %s: %d frames at %g fps, %d joints (model %s version %lld on %s)\n",
              out.c_str(), animation.motion.frame_count(), animation.motion.fps,
              animation.skeleton.size(), result.session.model().c_str(),
              static_cast<long long>(result.session.version()), result.session.device().c_str());
  return absl::OkStatus();
}

absl::Status RunClip(RetargetClient& client, const CommandLine& flags) {
  ASSIGN_OR_RETURN(const double fps, flags.GetDouble("fps", 30.0));
  if (!(fps > 0)) return absl::InvalidArgumentError("--fps must be positive");
  ASSIGN_OR_RETURN(const Inputs inputs, ReadInputs(flags, fps));
  RETURN_IF_ERROR(client.Connect());
  ASSIGN_OR_RETURN(const RetargetResult result,
                   client.Clip(inputs.spec, inputs.source.motion, inputs.source.motion.fps));
  return WriteResult(result, inputs, flags.Get("out"));
}

absl::Status RunStream(RetargetClient& client, const CommandLine& flags) {
  ASSIGN_OR_RETURN(const double fps_flag, flags.GetDouble("fps", 0.0));
  if (flags.Has("fps") && !(fps_flag > 0))
    return absl::InvalidArgumentError("--fps must be positive");
  ASSIGN_OR_RETURN(const int streams, flags.GetInt("streams", 1));
  if (streams < 1) return absl::InvalidArgumentError("--streams must be at least 1");
  const bool stage = flags.Switch("stage");
  if (stage && flags.Has("connections")) {
    return absl::InvalidArgumentError(
        "--stage sends every performer over one call: leave --connections out");
  }
  ASSIGN_OR_RETURN(const int connections, flags.GetInt("connections", stage ? 1 : streams));
  if (connections < 1 || connections > streams) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "--connections must be from 1 to --streams (%d), not %d", streams, connections));
  }
  ASSIGN_OR_RETURN(const double late_periods, flags.GetDouble("late-periods", 3.0));
  if (!(late_periods > 0)) return absl::InvalidArgumentError("--late-periods must be positive");
  std::optional<bool> skip_late;
  if (flags.Has("queue-policy")) {
    const std::string policy = flags.Get("queue-policy");
    if (policy != "skip-late" && policy != "answer-all") {
      return absl::InvalidArgumentError("--queue-policy must be skip-late or answer-all, not '" +
                                        policy + "'");
    }
    skip_late = policy == "skip-late";
  }
  ASSIGN_OR_RETURN(const Inputs inputs, ReadInputs(flags, fps_flag > 0 ? fps_flag : 30.0));
  RETURN_IF_ERROR(client.Connect());
  StreamOptions options;
  options.skip_late = skip_late;
  options.session = inputs.spec;
  options.source_motion = inputs.source.motion;
  options.fps = fps_flag > 0 ? fps_flag : inputs.source.motion.fps;
  options.late_periods = late_periods;
  options.keep_frames = flags.Has("out");
  if (stage) {
    std::printf("streaming %d frames at %g fps as a stage of %d performer%s to %s\n",
                options.source_motion.frame_count(), options.fps, streams, streams == 1 ? "" : "s",
                client.options().address.c_str());
  } else {
    std::printf("streaming %d frames at %g fps on %d stream%s over %d connection%s to %s\n",
                options.source_motion.frame_count(), options.fps, streams, streams == 1 ? "" : "s",
                connections, connections == 1 ? "" : "s", client.options().address.c_str());
  }
  const std::vector<StreamReport> reports =
      RunConcurrentStreams(client.options(), options, streams, connections, stage);
  std::fputs(FormatStreamTable(reports).c_str(), stdout);
  std::fflush(stdout);
  int failed = 0;
  for (const StreamReport& report : reports) failed += report.status.ok() ? 0 : 1;
  if (reports[0].status.ok() && flags.Has("out")) {
    RETURN_IF_ERROR(WriteResult(reports[0].result, inputs, flags.Get("out")));
  }
  if (failed > 0) {
    for (const StreamReport& report : reports) {
      if (!report.status.ok()) return report.status;  // the first failure
    }
  }
  return absl::OkStatus();
}

}  // namespace

int RunClientMain(const std::vector<std::string>& args) {
  if (args.empty()) {
    std::fputs(kClientUsage, stderr);
    return 2;
  }
  if (args[0] == "--help" || args[0] == "-h" || args[0] == "help") {
    std::fputs(kClientUsage, stdout);
    return 0;
  }
  auto parsed = Parse(args);
  if (!parsed.ok()) {
    std::fprintf(stderr, "retarget-client: %s\n\n%s",
                 std::string(parsed.status().message()).c_str(), kClientUsage);
    return 2;
  }
  absl::Status status;
  auto options = MakeClientOptions(parsed->flags);
  if (!options.ok()) {
    status = options.status();
  } else {
    auto client = RetargetClient::Create(*options);
    if (!client.ok()) {
      status = client.status();
    } else if (parsed->command == "models") {
      status = (*client)->Connect();
      if (status.ok()) status = RunModels(**client);
    } else if (parsed->command == "health") {
      status = (*client)->Connect();
      if (status.ok()) status = RunHealth(**client);
    } else if (parsed->command == "clip") {
      status = RunClip(**client, parsed->flags);
    } else {
      status = RunStream(**client, parsed->flags);
    }
  }
  if (!status.ok()) {
    std::fprintf(stderr, "retarget-client %s: error: %s: %s\n", parsed->command.c_str(),
                 absl::StatusCodeToString(status.code()).c_str(),
                 std::string(status.message()).c_str());
    return status.code() == absl::StatusCode::kInvalidArgument ? 2 : 1;
  }
  return 0;
}

}  // namespace retarget
