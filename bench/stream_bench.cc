// stream_bench: the serving benchmarks (issue 6), printed as Markdown tables.
//   stream_bench [--short] [--streams 1,8,16,32,48,64,96] [--seconds 6]
//                [--reload-streams 48] [--reload-write before|during] [--hidden 512] [--layers 2]
//                [--model-from DIR]
//                [--source CLIP --target CHARACTER (motion files)]
//                [--server-bin DIR/retarget-server] [--server-arg ARG]...
//                [--torch-threads N] [--blas-threads N] [--sweep-threads N]
//                [--precision auto|fp32|bf16 (default auto, as the server)]
//                [--server-cpus 0 --client-cpus 1] [--profile-streams 48]
//                [--overload-streams N|auto]
//                [--markdown FILE]
// 1. The network's batched step in-process (no server) at every batch size,
//    and one RetargetStream stepped alone (features + step + pose, batch 1).
// 2. A real retarget-server (default: beside this binary) on loopback over a
//    temporary MODELS_DIR holding a random-weight model of the paper's size
//    (--model-from models/NAME[/V]: a copy of that trained version instead);
//    N client streams (client/ load generator, one connection each) paced at
//    120 fps for --seconds: frames/s served, latency capture -> answer
//    (p50/p99), late/dropped, server RSS, the server's own batch metrics.
// 3. Hot reload: during the --reload-streams run a version 2 lands in the
//    models folder (CheckpointWriter, as the trainer writes it; written before
//    the run and renamed in, or with --reload-write during written then by
//    this process); new streams are opened until one gets it. Time to
//    served, failed RPCs, p99 during the swap vs before it.
// 4. --sweep-threads N: for torch x OpenBLAS threads in {1, 2}^2, the step
//    in-process and N served streams, each setting on a fresh server.
// --server-cpus / --client-cpus (lists, e.g. 0 or 0,1): the server child and
// this process (the load generator, one event loop: client/load_generator.h,
// and the in-process step timings) each on its own CPUs, so that neither
// takes the other's time; without them both share every core.
// --connections C: the load generator's streams over C connections (default 0:
// one per stream; 1: a stage sending every performer from one machine).
// --stage: the streams as the performers of one StreamStage call (a tick of
// every performer in one message each way) instead of a Stream call each.
// --profile-streams N: `perf record -g` of the server while N streams run, and
// `perf report`'s heaviest symbols (skipped with a note when perf is missing).
// --overload-streams N|auto: 2N streams for
//    --seconds, then N of them for 3 s more (auto: N = the most streams served
//    with <= 1 % dropped); p99, late and skipped frames during
//    the overload, the second after it and from then on, with the server's
//    default queue policy (skip late) and with every session answering all.
// --short (CI): N = 1 and 8 for 2 s, reload during the 8-stream run.
// Exit 1 when something is broken (server start/stop, a failed RPC, the new
// version never served, nothing answered); timing targets only print
// "missed", since a noisy machine must not fail a build.
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <string>
#include <thread>
#include <type_traits>
#include <vector>

#include <torch/torch.h>

#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "bench/server_process.h"
#include "client/latency_stats.h"
#include "client/load_generator.h"
#include "client/retarget_client.h"
#include "model/checkpoint/checkpoint_store.h"
#include "model/core/features.h"
#include "model/core/joint_map.h"
#include "model/core/motion_io.h"
#include "model/core/status_macros.h"
#include "model/nn/cpu_threads.h"
#include "model/nn/retarget_model.h"
#include "model/nn/stream_retargeter.h"
#include "proto/grpc_runtime.h"
#include "server/queue_policy.h"  // the server's default deadline, for the tables
#include "tests/model/nn/stream_test_util.h"

namespace retarget::bench {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

constexpr double kFps = 120.0;
constexpr char kModelName[] = "bench";
// Targets (issue 6).
constexpr double kP99TargetMs = 1000.0 / kFps;
constexpr int kStreamsTarget = 48;
constexpr double kSaturationRatioTarget = 0.7;
constexpr double kReloadTargetS = 2.0;
constexpr double kSwapP99Factor = 2.0;
// Overload: the answered frames' p99 target, in frame periods.
constexpr double kOverloadP99Periods = 3.0;
// Beyond this the new version is taken as never served (broken, not slow).
constexpr double kReloadGiveUpS = 30.0;

struct Options {
  std::vector<int> streams = {1, 8, 16, 32, 48, 64, 96};
  double seconds = 6.0;
  int reload_streams = 48;
  // Where version 2 is written: false = during the run, by this process (on
  // the load generator's cores), true = before it, into a folder beside the
  // models folder, then published into it by a rename a third of the way in,
  // as a trainer on another machine publishes a finished version: the swap
  // then measures only the server's share (load, hash, check, the first
  // steps of the new version), not the writer's on the load generator's core.
  bool reload_write_before = true;
  int hidden = 512;
  int layers = 2;
  // A trained model's version folder (--model-from models/default/4, or
  // models/default for its newest) to serve instead of a random one of
  // --hidden x --layers: copied into the bench's own models folder (and again
  // as version 2 for the reload run), never written to.
  std::string model_from;
  // Motion files (BVH, glTF) for the streams' source clip and the target
  // character instead of the procedural walk and body (22 joints each): real
  // characters carry their whole hierarchy in every frame both ways.
  std::string source_file, target_file;
  CpuThreads threads = DefaultServingThreads();
  // The server's --precision and the in-process model's ("auto" resolved).
  Precision precision = ParsePrecision("auto").value();
  std::string server_bin;
  std::vector<std::string> server_args;
  std::string markdown;
  int sweep_streams = 0;  // > 0: compare thread settings at this many streams
  std::vector<int> server_cpus, client_cpus;  // empty: not pinned
  int profile_streams = 0;  // > 0: perf profile of the server at this many streams
  // The load generator's connections (RunConcurrentStreams): 0 = one per stream
  // (a capture station per performer), 1 = every stream over one (a stage's
  // performers from one machine).
  int connections = 0;
  bool stage = false;  // the streams as one StreamStage call's performers
  // > 0: the overload run at twice this many streams (kAutoOverload: twice the
  // largest run of this bench that was served clean).
  int overload_streams = 0;
};
constexpr int kAutoOverload = -1;
// The overload run: twice the streams for --seconds, then half of them for this long.
constexpr double kAfterOverloadS = 3.0;

double Seconds(Clock::duration d) { return std::chrono::duration<double>(d).count(); }

// The client's late mark for `stream`'s frames (late_periods of the bench's fps), ms.
double LateMs(const StreamOptions& stream) { return stream.late_periods * 1000.0 / kFps; }

// Version `version` of the served model in `models_dir`: a copy of
// --model-from, else a random network of --hidden x --layers. Its folder.
absl::StatusOr<std::string> SaveBenchModel(const Options& options, const std::string& models_dir,
                                           unsigned seed, int64_t version) {
  if (options.model_from.empty()) {
    return testing::SaveRandomModel(models_dir, kModelName, options.hidden, options.layers, seed,
                                    version);
  }
  // Published as the trainer publishes a version (CheckpointWriter: a
  // temporary folder renamed into place) under the bench's name, after
  // ReadCheckpoint has checked the original (manifest, weights' checksum).
  absl::StatusOr<LoadedCheckpoint> from = ReadCheckpoint(options.model_from);
  if (!from.ok()) {
    return absl::Status(from.status().code(),
                        absl::StrCat("--model-from: ", from.status().message()));
  }
  return CheckpointWriter::WriteVersion(
      models_dir, kModelName, version, from->manifest,
      [&from](const std::string& weights_path) -> absl::Status {
        std::error_code ec;
        fs::copy_file(from->weights_path, weights_path, ec);
        if (ec) {
          return absl::InternalError(
              absl::StrCat("--model-from: cannot copy ", from->weights_path, ": ", ec.message()));
        }
        return absl::OkStatus();
      });
}

// ---- in-process step rates ----

struct StepRate {
  int batch = 0;
  double median_ms = 0;
  double frames_per_s() const { return median_ms > 0 ? batch * 1000.0 / median_ms : 0; }
};

// Times `step` (one call = `batch` frames) for at least `min_s` and 10 calls,
// after a warm-up; the median call. `prepare`, when set, runs before each call,
// untimed.
StepRate TimeCalls(int batch, double min_s, const std::function<void()>& step,
                   const std::function<void()>& prepare = nullptr) {
  for (int i = 0; i < 5; ++i) {
    if (prepare) prepare();
    step();
  }
  std::vector<double> ms;
  const Clock::time_point start = Clock::now();
  while (ms.size() < 10 || Seconds(Clock::now() - start) < min_s) {
    if (prepare) prepare();
    const Clock::time_point t0 = Clock::now();
    step();
    ms.push_back(1000.0 * Seconds(Clock::now() - t0));
  }
  std::sort(ms.begin(), ms.end());
  return StepRate{batch, ms[ms.size() / 2]};
}

// The skeleton vectors of the bench's source and target (1, 66): the residual
// variant derives body ratios from them, which random numbers would not give.
struct SkeletonRows {
  torch::Tensor source, target;
};

SkeletonRows SkeletonRowsOf(const Skeleton& source, const Skeleton& target) {
  auto row = [](const Skeleton& skeleton) {
    return SkeletonRow(
        SkeletonVector(CanonicalRestTransforms(skeleton, testing::MapOrDie(skeleton))));
  };
  return {row(source), row(target)};
}

StepRate TimeNetworkStep(const RetargetModel& model, const SkeletonRows& rows, int batch,
                         double min_s) {
  torch::NoGradGuard no_grad;
  const torch::Tensor x = torch::randn({batch, kFrameFeatureSize});
  // Each stream's fixed terms are computed when it opens, as served.
  const Conditioning cond = model.Condition(rows.source.expand({batch, -1}).contiguous(),
                                            rows.target.expand({batch, -1}).contiguous());
  torch::Tensor copy_rotations;
  if (model.config().residual()) {
    copy_rotations = torch::zeros({batch, kCanonicalJointCount, 4});
    copy_rotations.select(2, 0).fill_(1.0);  // identity rotations
  }
  RecurrentState state = model.InitialState(batch);
  return TimeCalls(batch, min_s,
                   [&] { state = model.Step(x, cond, state, copy_rotations).state; });
}

// One RetargetStream through the whole per-frame path, batch 1.
absl::StatusOr<StepRate> TimeStreamAlone(std::shared_ptr<const RetargetModel> model,
                                         const Animation& source, const Skeleton& target,
                                         double min_s) {
  RetargetStreamOptions options;
  options.fps = source.motion.fps;
  ASSIGN_OR_RETURN(
      std::unique_ptr<RetargetStream> stream,
      RetargetStream::Create(std::move(model), source.skeleton, testing::MapOrDie(source.skeleton),
                             target, testing::MapOrDie(target), options));
  int frame = 0;
  absl::Status status;
  StepRate rate = TimeCalls(1, min_s, [&] {
    if (!status.ok()) return;
    status = stream->Push(source.motion, frame).status();
    frame = (frame + 1) % source.motion.frame_count();
  });
  RETURN_IF_ERROR(status);
  return rate;
}

// StepStreams of `batch` streams, as the server's inference thread runs it
// (the batch's states and conditionings gathered, the step, each stream's
// state and pose written back); the streams' features are prepared before
// each timed call, as the server prepares them on its gRPC threads.
absl::StatusOr<StepRate> TimeStreamsStep(std::shared_ptr<const RetargetModel> model,
                                         const Animation& source, const Skeleton& target, int batch,
                                         double min_s) {
  RetargetStreamOptions options;
  options.fps = source.motion.fps;
  std::vector<std::unique_ptr<RetargetStream>> owned;
  std::vector<RetargetStream*> streams;
  for (int i = 0; i < batch; ++i) {
    ASSIGN_OR_RETURN(
        std::unique_ptr<RetargetStream> stream,
        RetargetStream::Create(model, source.skeleton, testing::MapOrDie(source.skeleton), target,
                               testing::MapOrDie(target), options));
    streams.push_back(stream.get());
    owned.push_back(std::move(stream));
  }
  int frame = 0;
  absl::Status status;
  StepRate rate = TimeCalls(
      batch, min_s,
      [&] {
        if (status.ok()) status = StepStreams(*model, streams);
      },
      [&] {
        for (RetargetStream* stream : streams) {
          if (status.ok()) status = stream->Prepare(source.motion, frame);
        }
        frame = (frame + 1) % source.motion.frame_count();
      });
  RETURN_IF_ERROR(status);
  return rate;
}

// ---- served streams ----

struct ServedRun {
  int streams = 0;
  int sent = 0, answered = 0, late = 0, skipped = 0, missing = 0, failed = 0;
  double served_per_s = 0;
  LatencyStats latency;
  MemoryUsage memory;
  double mean_batch = 0, mean_compute_ms = 0, mean_queue_ms = 0;
  // The server's CPU per frame it received (/proc/PID/stat), and that less its
  // network steps' (/metrics: retarget_step_cpu_seconds_total; 0 from a
  // server without that metric, so the column then is the whole CPU).
  double cpu_ms_per_frame = 0, outside_step_ms_per_frame = 0;
  // The server's threads' context switches per frame it received.
  double switches_per_frame = 0;
  std::string first_error;
  std::vector<StreamReport> reports;
  double offered_per_s() const { return streams * kFps; }
  int dropped() const { return late + skipped + missing; }
};

double Delta(const std::map<std::string, double>& before,
             const std::map<std::string, double>& after, const std::string& name) {
  auto b = before.find(name);
  auto a = after.find(name);
  return (a == after.end() ? 0 : a->second) - (b == before.end() ? 0 : b->second);
}

void Summarize(const std::vector<StreamReport>& reports, ServedRun* run) {
  double longest_s = 0;
  for (const StreamReport& r : reports) {
    run->sent += r.frames_sent;
    run->answered += r.answered;
    run->late += r.late;
    run->skipped += r.skipped;
    run->missing += r.missing;
    run->latency.Merge(r.latency_ms);
    longest_s = std::max(longest_s, r.wall_s - r.open_ms / 1000.0);
    if (!r.status.ok()) {
      if (run->failed++ == 0) run->first_error = std::string(r.status.ToString());
    }
  }
  run->served_per_s = longest_s > 0 ? run->answered / longest_s : 0;
}

// The streams' source clip (cycled to any length) and target character:
// --source / --target, else the procedural average walk onto the tall body.
struct BenchClip {
  Animation source;  // at its own rate; Frames() plays it at 120 fps
  Skeleton target;
  std::string label;

  // `frames` frames of the source at 120 fps, from its first frame on, the
  // clip starting over at its end.
  Animation Frames(int frames) const {
    if (source.motion.frame_count() == 0) {
      return testing::ProceduralClip("average", "walk", frames, kFps);
    }
    Animation out;
    out.skeleton = source.skeleton;
    Motion& m = out.motion;
    m.fps = kFps;
    m.joint_count = source.motion.joint_count;
    const int n = source.motion.frame_count();
    const size_t joints = static_cast<size_t>(m.joint_count);
    for (int f = 0; f < frames; ++f) {
      const size_t from = static_cast<size_t>(f % n) * joints;
      const auto copy = [&](const auto& in, auto& to) {
        if (!in.empty()) to.insert(to.end(), in.begin() + from, in.begin() + from + joints);
      };
      copy(source.motion.translations, m.translations);
      copy(source.motion.rotations, m.rotations);
      copy(source.motion.scales, m.scales);
    }
    return out;
  }
};

absl::StatusOr<BenchClip> LoadBenchClip(const Options& options) {
  BenchClip clip;
  if (options.source_file.empty() != options.target_file.empty()) {
    return absl::InvalidArgumentError("--source and --target go together");
  }
  if (options.source_file.empty()) {
    clip.target = testing::ProceduralClip("tall", "walk", 1, kFps).skeleton;
    clip.label = absl::StrFormat("the procedural average walk onto the tall body (%d joints each)",
                                 static_cast<int>(clip.target.joints.size()));
    return clip;
  }
  ASSIGN_OR_RETURN(clip.source, ReadMotionFile(options.source_file));
  if (clip.source.motion.frame_count() == 0) {
    return absl::InvalidArgumentError("--source " + options.source_file + ": no frames");
  }
  ASSIGN_OR_RETURN(const Animation target, ReadMotionFile(options.target_file));
  clip.target = target.skeleton;
  clip.label = absl::StrFormat("%s (%d joints, %d frames, played at 120 fps) onto %s (%d joints)",
                               options.source_file,
                               static_cast<int>(clip.source.skeleton.joints.size()),
                               clip.source.motion.frame_count(), options.target_file,
                               static_cast<int>(clip.target.joints.size()));
  return clip;
}

struct Bench {
  Options options;
  BenchClip clip;
  ServerProcess* server = nullptr;
  ClientOptions client;
  StreamOptions stream;  // its source motion lasts options.seconds at 120 fps
  StreamOptions probe;   // two frames: opens a session, checks its version
};

// Runs `n` streams; `during`, when set, runs on this thread meanwhile.
ServedRun RunStreams(const Bench& bench, int n, const StreamOptions& stream,
                     const std::function<void()>& during = nullptr) {
  ServedRun run;
  run.streams = n;
  const auto before = bench.server->Metrics();
  const absl::StatusOr<double> cpu_before = bench.server->CpuSeconds();
  const absl::StatusOr<int64_t> switches_before = bench.server->ContextSwitches();
  std::vector<StreamReport> reports;
  std::thread load([&] {
    reports = RunConcurrentStreams(bench.client, stream, n, bench.options.connections,
                                   bench.options.stage);
  });
  if (during) during();
  load.join();
  Summarize(reports, &run);
  if (auto memory = bench.server->Memory(); memory.ok()) run.memory = *memory;
  const auto after = bench.server->Metrics();
  const absl::StatusOr<double> cpu_after = bench.server->CpuSeconds();
  const absl::StatusOr<int64_t> switches_after = bench.server->ContextSwitches();
  if (before.ok() && after.ok()) {
    const double batches = Delta(*before, *after, "retarget_batch_size_count");
    const double frames = Delta(*before, *after, "retarget_queue_latency_us_count");
    if (batches > 0) {
      run.mean_batch = Delta(*before, *after, "retarget_batch_size_sum") / batches;
      run.mean_compute_ms =
          Delta(*before, *after, "retarget_compute_latency_us_sum") / batches / 1e3;
    }
    if (frames > 0) {
      run.mean_queue_ms = Delta(*before, *after, "retarget_queue_latency_us_sum") / frames / 1e3;
    }
    const double received = Delta(*before, *after, "retarget_frames_in_total");
    if (received > 0 && cpu_before.ok() && cpu_after.ok()) {
      const double cpu_s = *cpu_after - *cpu_before;
      const double step_s = Delta(*before, *after, "retarget_step_cpu_seconds_total");
      run.cpu_ms_per_frame = cpu_s / received * 1e3;
      run.outside_step_ms_per_frame = (cpu_s - step_s) / received * 1e3;
    }
    if (received > 0 && switches_before.ok() && switches_after.ok()) {
      run.switches_per_frame = static_cast<double>(*switches_after - *switches_before) / received;
    }
  }
  run.reports = std::move(reports);
  return run;
}

// A stream's frames captured in a time window (StreamReport::frame_latency_ms).
struct FrameWindow {
  LatencyStats latency;         // answered frames, capture to answer on the client
  LatencyStats server_latency;  // the same frames' receipt to send on the server
  int answered = 0, late = 0, skipped = 0, missing = 0;
};

// Adds the frames of `r` captured in [from_s, to_s) of its schedule (seconds
// after its schedule_start) to `w`; answered later than `late_ms` is late.
void AddToWindow(const StreamReport& r, double from_s, double to_s, double late_ms,
                 FrameWindow* w) {
  for (size_t i = 0; i < r.frame_latency_ms.size(); ++i) {
    const double t = i / kFps;
    if (t < from_s || t >= to_s) continue;
    const double ms = r.frame_latency_ms[i];
    if (ms == -2.0) {
      ++w->skipped;
    } else if (ms < 0) {
      ++w->missing;
    } else {
      ++w->answered;
      w->latency.Add(ms);
      if (i < r.frame_server_latency_ms.size()) w->server_latency.Add(r.frame_server_latency_ms[i]);
      if (ms > late_ms) ++w->late;
    }
  }
}

struct Reload {
  bool served = false;
  double write_s = 0;         // CheckpointWriter: write + rename (before the run or during it)
  double publish_s = 0;       // --reload-write before: the rename into the models folder
  double served_after_s = 0;  // version folder complete -> a new stream opened on it
  int probes = 0;
  int failed_probes = 0;
  std::string write_error;
  double steady_p99_ms = 0, swap_p99_ms = 0;
  // The same frames' receipt to send on the server.
  double steady_server_p99_ms = 0, swap_server_p99_ms = 0;
  int steady_frames = 0, swap_frames = 0;
  ServedRun run;
};

// The n-stream run with version 2 landing a third of the way in (written then,
// or written before the run into `staging_dir` and renamed into place then).
Reload RunReload(const Bench& bench, const std::string& models_dir, const std::string& staging_dir,
                 int n) {
  Reload reload;
  const bool written_before = bench.options.reload_write_before;
  // Version 2 written now (into `dir`): its path, or the error in reload.
  auto write = [&](const std::string& dir) -> std::string {
    const Clock::time_point start = Clock::now();
    absl::StatusOr<std::string> path =
        SaveBenchModel(bench.options, dir, /*seed=*/8, /*version=*/2);
    reload.write_s = Seconds(Clock::now() - start);
    if (!path.ok()) {
      reload.write_error = std::string(path.status().ToString());
      return "";
    }
    return *path;
  };
  std::string staged;
  if (written_before) {
    std::error_code ec;
    fs::create_directories(staging_dir, ec);  // an error shows in the write's
    staged = write(staging_dir);
    if (staged.empty()) return reload;
  }
  StreamOptions stream = bench.stream;
  stream.keep_latencies = true;
  Clock::time_point write_start, written, served;
  reload.run = RunStreams(bench, n, stream, [&] {
    std::this_thread::sleep_for(
        std::chrono::milliseconds(static_cast<int64_t>(bench.options.seconds * 1000 / 3)));
    write_start = Clock::now();
    if (written_before) {
      // One rename: the version folder appears complete, as CheckpointWriter's own does.
      std::error_code ec;
      fs::rename(staged, fs::path(models_dir) / kModelName / fs::path(staged).filename(), ec);
      if (ec) {
        reload.write_error = "publishing " + staged + ": " + ec.message();
        return;
      }
      written = Clock::now();
      reload.publish_s = Seconds(written - write_start);
    } else {
      if (write(models_dir).empty()) return;
      written = Clock::now();
    }
    ClientOptions options = bench.client;
    options.connection_id = 1 << 20;
    auto client = RetargetClient::Create(options);
    while (client.ok() && Seconds(Clock::now() - written) < kReloadGiveUpS) {
      ++reload.probes;
      absl::StatusOr<StreamReport> report = (*client)->Stream(bench.probe);
      if (!report.ok() || !report->status.ok()) {
        ++reload.failed_probes;
      } else if (report->result.session.version() == 2) {
        served = Clock::now();
        reload.served = true;
        reload.served_after_s = Seconds(served - written);
        break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
  });
  if (!reload.served) return reload;
  // Steady: after a quarter second of warm-up, before the write. Swap: from
  // the write to half a second after the new version was first served.
  FrameWindow steady, swap;
  const Clock::time_point swap_end = served + std::chrono::milliseconds(500);
  const double late_ms = LateMs(stream);
  for (const StreamReport& r : reload.run.reports) {
    const double write_s = Seconds(write_start - r.schedule_start);
    AddToWindow(r, 0.25, write_s, late_ms, &steady);
    AddToWindow(r, write_s, Seconds(swap_end - r.schedule_start), late_ms, &swap);
  }
  reload.steady_p99_ms = steady.latency.Percentile(99);
  reload.swap_p99_ms = swap.latency.Percentile(99);
  reload.steady_server_p99_ms = steady.server_latency.Percentile(99);
  reload.swap_server_p99_ms = swap.server_latency.Percentile(99);
  reload.steady_frames = steady.answered;
  reload.swap_frames = swap.answered;
  return reload;
}

// ---- overload: twice the sustainable load, then back ----

struct Overload {
  int base = 0;  // streams that stay; as many more come and go
  bool answer_all = false;  // the sessions' queue policy (else the server's default)
  int failed = 0;
  std::string first_error;
  // By capture time: during the overload (every stream, after half a second of
  // opening), the second after it and from then on (the staying streams).
  FrameWindow during, settling, after;
};

// 2 x `base` streams for `overload_s`, then `base` of them for kAfterOverloadS
// more, all opened together (two event loops on the load generator's core).
Overload RunOverload(const Bench& bench, int base, double overload_s, bool answer_all) {
  Overload result;
  result.base = base;
  result.answer_all = answer_all;
  StreamOptions leaving = bench.stream;
  leaving.keep_latencies = true;
  if (answer_all) leaving.skip_late = false;
  const Animation walk =
      bench.clip.Frames(static_cast<int>((overload_s + kAfterOverloadS) * kFps));
  StreamOptions staying = leaving;
  staying.source_motion = walk.motion;
  leaving.source_motion = walk.motion;
  TruncateFrames(&leaving.source_motion, static_cast<int>(overload_s * kFps));
  ClientOptions leaving_client = bench.client;
  leaving_client.connection_id = 1 << 16;  // connections apart from the staying ones
  std::vector<StreamReport> stayed, left;
  const int connections = bench.options.connections;
  const bool stage = bench.options.stage;
  std::thread staying_loop(
      [&] { stayed = RunConcurrentStreams(bench.client, staying, base, connections, stage); });
  left = RunConcurrentStreams(leaving_client, leaving, base, connections, stage);
  staying_loop.join();
  const double late_ms = LateMs(leaving);
  const double end_s = overload_s + kAfterOverloadS;
  for (const std::vector<StreamReport>* group : {&stayed, &left}) {
    for (const StreamReport& r : *group) {
      if (!r.status.ok() && result.failed++ == 0) result.first_error = r.status.ToString();
      AddToWindow(r, 0.5, overload_s, late_ms, &result.during);
    }
  }
  for (const StreamReport& r : stayed) {
    AddToWindow(r, overload_s, overload_s + 1.0, late_ms, &result.settling);
    AddToWindow(r, overload_s + 1.0, end_s, late_ms, &result.after);
  }
  return result;
}

// ---- the server ----

// Runs `command` with /bin/sh; its stdout and stderr in *output, its exit status.
int RunCommand(const std::string& command, std::string* output) {
  output->clear();
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  if (pipe == nullptr) return -1;
  char buffer[4096];
  size_t got = 0;
  while ((got = fread(buffer, 1, sizeof(buffer), pipe)) > 0) output->append(buffer, got);
  const int status = pclose(pipe);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

// Where the server and the load generator ran, for the tables' headings.
std::string Placement(const Options& options) {
  if (options.server_cpus.empty() && options.client_cpus.empty()) {
    return "shared: server and load generator on every core";
  }
  auto list = [](const std::vector<int>& cpus) {
    return cpus.empty() ? std::string("any") : absl::StrJoin(cpus, ",");
  };
  return absl::StrFormat("pinned: server on CPU %s, load generator on CPU %s",
                         list(options.server_cpus), list(options.client_cpus));
}

std::string ConnectionsNote(const Options& options) {
  if (options.stage) return "every stream a performer of one StreamStage call";
  return options.connections <= 0
             ? "each stream on its own connection"
             : absl::StrFormat("the streams over %d connection%s", options.connections,
                               options.connections == 1 ? "" : "s");
}

std::vector<std::string> ServerArgs(const Options& options, const CpuThreads& threads) {
  std::vector<std::string> args = {"--torch-threads", std::to_string(threads.torch_threads),
                                   "--blas-threads",  std::to_string(threads.blas_threads),
                                   "--precision",     PrecisionName(options.precision)};
  args.insert(args.end(), options.server_args.begin(), options.server_args.end());
  return args;
}

// Starts the server and waits until its health check says SERVING.
absl::StatusOr<std::unique_ptr<ServerProcess>> StartServer(const Options& options,
                                                           const std::vector<std::string>& args,
                                                           const std::string& models_dir,
                                                           const std::string& log) {
  ASSIGN_OR_RETURN(std::unique_ptr<ServerProcess> server,
                   ServerProcess::Start(options.server_bin, models_dir, args, log,
                                        /*timeout_s=*/30.0, options.server_cpus));
  ClientOptions client_options;
  client_options.address = server->address();
  ASSIGN_OR_RETURN(std::unique_ptr<RetargetClient> client, RetargetClient::Create(client_options));
  const Clock::time_point start = Clock::now();
  while (Seconds(Clock::now() - start) < 60) {
    absl::StatusOr<HealthReport> health = client->Health();
    if (health.ok() && health->serving) return server;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return absl::UnavailableError("the server never became ready:\n" + FileTail(log));
}

// ---- report ----

const char* Verdict(bool met) { return met ? "met" : "**missed**"; }

absl::StatusOr<Options> ParseOptions(int argc, char** argv) {
  Options options;
  bool streams_given = false, seconds_given = false, reload_given = false;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    auto value = [&]() -> absl::StatusOr<std::string> {
      if (i + 1 >= argc) return absl::InvalidArgumentError(arg + " needs a value");
      return std::string(argv[++i]);
    };
    auto number = [&](auto* out) -> absl::Status {
      ASSIGN_OR_RETURN(const std::string text, value());
      double v = 0;
      if (!absl::SimpleAtod(text, &v) || !(v >= 0)) {
        return absl::InvalidArgumentError(absl::StrFormat("%s: bad value '%s'", arg, text));
      }
      *out = static_cast<std::remove_pointer_t<decltype(out)>>(v);
      return absl::OkStatus();
    };
    if (arg == "--short") {
      if (!streams_given) options.streams = {1, 8};
      if (!seconds_given) options.seconds = 2.0;
      if (!reload_given) options.reload_streams = 8;
    } else if (arg == "--streams") {
      ASSIGN_OR_RETURN(const std::string text, value());
      options.streams.clear();
      for (absl::string_view part : absl::StrSplit(text, ',')) {
        int n = 0;
        if (!absl::SimpleAtoi(part, &n) || n < 1) {
          return absl::InvalidArgumentError("--streams: bad list '" + text + "'");
        }
        options.streams.push_back(n);
      }
      streams_given = true;
    } else if (arg == "--seconds") {
      RETURN_IF_ERROR(number(&options.seconds));
      seconds_given = true;
    } else if (arg == "--reload-streams") {
      RETURN_IF_ERROR(number(&options.reload_streams));
      reload_given = true;
    } else if (arg == "--reload-write") {
      ASSIGN_OR_RETURN(const std::string when, value());
      if (when != "before" && when != "during") {
        return absl::InvalidArgumentError("--reload-write: before or during, not '" + when + "'");
      }
      options.reload_write_before = when == "before";
    } else if (arg == "--model-from") {
      // A version folder, or a model folder for its newest version.
      ASSIGN_OR_RETURN(const std::string path, value());
      absl::StatusOr<std::string> resolved = ResolveModelPath(path);
      if (!resolved.ok()) {
        return absl::Status(resolved.status().code(),
                            absl::StrCat("--model-from: ", resolved.status().message()));
      }
      options.model_from = *std::move(resolved);
    } else if (arg == "--source") {
      ASSIGN_OR_RETURN(options.source_file, value());
    } else if (arg == "--target") {
      ASSIGN_OR_RETURN(options.target_file, value());
    } else if (arg == "--hidden") {
      RETURN_IF_ERROR(number(&options.hidden));
    } else if (arg == "--layers") {
      RETURN_IF_ERROR(number(&options.layers));
    } else if (arg == "--torch-threads") {
      RETURN_IF_ERROR(number(&options.threads.torch_threads));
    } else if (arg == "--blas-threads") {
      RETURN_IF_ERROR(number(&options.threads.blas_threads));
    } else if (arg == "--precision") {
      ASSIGN_OR_RETURN(const std::string name, value());
      ASSIGN_OR_RETURN(options.precision, ParsePrecision(name));  // "auto": this CPU
    } else if (arg == "--server-bin") {
      ASSIGN_OR_RETURN(options.server_bin, value());
    } else if (arg == "--server-arg") {
      ASSIGN_OR_RETURN(std::string server_arg, value());
      options.server_args.push_back(std::move(server_arg));
    } else if (arg == "--sweep-threads") {
      RETURN_IF_ERROR(number(&options.sweep_streams));
    } else if (arg == "--server-cpus" || arg == "--client-cpus") {
      ASSIGN_OR_RETURN(const std::string list, value());
      std::vector<int>& cpus = arg == "--server-cpus" ? options.server_cpus : options.client_cpus;
      for (absl::string_view item : absl::StrSplit(list, ',')) {
        int cpu = -1;
        if (!absl::SimpleAtoi(item, &cpu) || cpu < 0) {
          return absl::InvalidArgumentError(arg + " expects CPU numbers like 0 or 0,1, got '" +
                                            list + "'");
        }
        cpus.push_back(cpu);
      }
    } else if (arg == "--overload-streams") {
      ASSIGN_OR_RETURN(const std::string text, value());
      if (text == "auto") {
        options.overload_streams = kAutoOverload;
      } else if (!absl::SimpleAtoi(text, &options.overload_streams) ||
                 options.overload_streams < 1) {
        return absl::InvalidArgumentError("--overload-streams: a count >= 1 or auto, not '" +
                                          text + "'");
      }
    } else if (arg == "--profile-streams") {
      RETURN_IF_ERROR(number(&options.profile_streams));
    } else if (arg == "--connections") {
      RETURN_IF_ERROR(number(&options.connections));
    } else if (arg == "--stage") {
      options.stage = true;
    } else if (arg == "--markdown") {
      ASSIGN_OR_RETURN(options.markdown, value());
    } else {
      return absl::InvalidArgumentError("unknown argument '" + arg + "'");
    }
  }
  if (options.server_bin.empty()) {
    options.server_bin =
        (fs::canonical("/proc/self/exe").parent_path() / "retarget-server").string();
  }
  if (!(options.seconds >= 1.0)) return absl::InvalidArgumentError("--seconds must be >= 1");
  if (options.threads.torch_threads < 1) {
    return absl::InvalidArgumentError("--torch-threads must be >= 1");
  }
  return options;
}

int Main(int argc, char** argv) {
  SetMutexDeadlockDetectionForBuild();
  absl::StatusOr<Options> parsed = ParseOptions(argc, argv);
  if (!parsed.ok()) {
    std::fprintf(stderr, "stream_bench: %s\n", std::string(parsed.status().message()).c_str());
    return 2;
  }
  Bench bench;
  bench.options = *parsed;
  const Options& options = bench.options;
  if (!options.client_cpus.empty() && !PinTo(options.client_cpus)) {
    std::fprintf(stderr, "stream_bench: --client-cpus: %s\n", std::strerror(errno));
    return 2;
  }
  // The server's settings, here and there (it gets them as flags below).
  ApplyCpuThreads(options.threads);
  const std::string threads =
      DescribeCpuThreads() + ", GRUs " + PrecisionName(options.precision);
  std::string out;
  int errors = 0;
  auto error = [&](const std::string& what) {
    ++errors;
    std::fprintf(stderr, "stream_bench: ERROR: %s\n", what.c_str());
    out += "\nERROR: " + what + "\n";
  };

  absl::StatusOr<BenchClip> clip = LoadBenchClip(options);
  if (!clip.ok()) {
    std::fprintf(stderr, "stream_bench: %s\n", clip.status().ToString().c_str());
    return 1;
  }
  bench.clip = *std::move(clip);

  char pattern[] = "/tmp/stream_bench.XXXXXX";
  if (mkdtemp(pattern) == nullptr) {
    std::perror("mkdtemp");
    return 1;
  }
  // Removed on every way out, unless a run with errors keeps it to look at.
  struct WorkDir {
    std::string path;
    bool keep = false;
    ~WorkDir() {
      std::error_code ignored;
      if (!keep) fs::remove_all(path, ignored);
    }
  } work_dir{pattern};
  const std::string& work = work_dir.path;
  const std::string models_dir = work + "/models";
  fs::create_directories(models_dir);
  const absl::StatusOr<std::string> version_dir =
      SaveBenchModel(options, models_dir, /*seed=*/7, /*version=*/1);
  if (!version_dir.ok()) {
    std::fprintf(stderr, "stream_bench: %s\n", version_dir.status().ToString().c_str());
    return 1;
  }
  const int frames = static_cast<int>(options.seconds * kFps);
  const Animation source = bench.clip.Frames(frames);
  const Skeleton& target = bench.clip.target;

  // 1. In-process rates (the server is not running yet).
  std::vector<int> batches = options.streams;
  std::vector<StepRate> raw, streams_step;  // per batch size: the step alone, StepStreams
  StepRate alone;
  absl::StatusOr<std::shared_ptr<const RetargetModel>> model =
      RetargetModel::Load(*version_dir, torch::kCPU, options.precision);
  if (!model.ok()) {
    std::fprintf(stderr, "stream_bench: %s\n", model.status().ToString().c_str());
    return 1;
  }
  const double min_s = options.seconds >= 4 ? 1.0 : 0.3;
  const SkeletonRows rows = SkeletonRowsOf(source.skeleton, target);
  {
    for (int b : batches) {
      raw.push_back(TimeNetworkStep(**model, rows, b, min_s));
      absl::StatusOr<StepRate> batched = TimeStreamsStep(*model, source, target, b, min_s);
      if (batched.ok()) {
        streams_step.push_back(*batched);
      } else {
        error(absl::StrCat("StepStreams at batch ", b, ": ", batched.status().ToString()));
        streams_step.push_back(StepRate{b, 0});
      }
    }
    absl::StatusOr<StepRate> stream_alone = TimeStreamAlone(*model, source, target, min_s);
    if (stream_alone.ok()) {
      alone = *stream_alone;
    } else {
      error("one stream alone: " + stream_alone.status().ToString());
    }
  }
  auto raw_rate = [&](int streams) {
    for (const StepRate& r : raw) {
      if (r.batch == streams) return r.frames_per_s();
    }
    return 0.0;
  };
  const NetworkConfig& served = (*model)->config();
  // bf16 asked for, a model that measured it no faster keeps float32
  // (NknNetwork::SetRecurrentPrecision): say what ran, not only what was asked.
  const bool ran_float32 = (*model)->precision() == Precision::kBFloat16 &&
                           (*model)->bf16_from_batch() == NknNetwork::kBf16Never;
  const char* bf16_path = (*model)->precision() != Precision::kBFloat16 || ran_float32 ? ""
                          : (*model)->bf16_through_kernel() ? " through the AVX512-BF16 kernel"
                                                            : " through LibTorch's GRU";
  out += "Clip: " + bench.clip.label + ".\n\n";
  out += absl::StrFormat(
      "### Network step in-process (%s%d x %d GRU, %s%s%s)\n\n",
      options.model_from.empty() ? ""
                                 : absl::StrCat(options.model_from, ": ", served.variant, ", "),
      served.layers, served.hidden_size, threads,
      ran_float32 ? " (run in float32: bf16 measured no faster on this CPU)" : "", bf16_path);
  out +=
      "| batch | step ms (median) | frames/s | x batch 1 | StepStreams ms (median) | "
      "StepStreams frames/s |\n|---:|---:|---:|---:|---:|---:|\n";
  for (size_t i = 0; i < raw.size(); ++i) {
    const StepRate& r = raw[i];
    out += absl::StrFormat(
        "| %d | %.2f | %.0f | %.1f | %.2f | %.0f |\n", r.batch, r.median_ms, r.frames_per_s(),
        raw.front().frames_per_s() > 0 ? r.frames_per_s() / raw.front().frames_per_s() : 0.0,
        streams_step[i].median_ms, streams_step[i].frames_per_s());
  }
  out +=
      "\nStep: NknNetwork's step alone on a batched state. StepStreams: the same batch as the "
      "server's inference thread steps it (the streams' states and fixed terms gathered, the "
      "step, each stream's state and target pose written back; features prepared untimed).\n";
  out += absl::StrFormat(
      "\nOne stream stepped alone (RetargetStream::Push: features, step, pose; batch 1): "
      "%.2f ms/frame, %.0f frames/s.\n",
      alone.median_ms, alone.frames_per_s());

  // 2. The server.
  const std::vector<std::string> server_args = ServerArgs(options, options.threads);
  absl::StatusOr<std::unique_ptr<ServerProcess>> server =
      StartServer(options, server_args, models_dir, work + "/server.log");
  if (!server.ok()) {
    std::fprintf(stderr, "stream_bench: %s\n", server.status().ToString().c_str());
    return 1;
  }
  bench.server = server->get();
  bench.client.address = bench.server->address();
  bench.stream.session.model = kModelName;
  bench.stream.session.source = source.skeleton;
  bench.stream.session.target = target;
  bench.stream.source_motion = source.motion;
  bench.stream.fps = kFps;
  bench.stream.keep_frames = false;
  bench.probe = bench.stream;
  bench.probe.source_motion = bench.clip.Frames(2).motion;
  const absl::StatusOr<MemoryUsage> idle_memory = bench.server->Memory();

  std::vector<ServedRun> runs;
  for (int n : options.streams) {
    std::fprintf(stderr, "stream_bench: %d streams for %.0f s\n", n, options.seconds);
    runs.push_back(RunStreams(bench, n, bench.stream));
    const ServedRun& run = runs.back();
    if (run.failed > 0) {
      error(
          absl::StrFormat("%d streams: %d failed RPCs, first: %s", n, run.failed, run.first_error));
    }
    if (run.answered == 0) error(absl::StrFormat("%d streams: no frame answered", n));
  }
  out += absl::StrFormat(
      "\n### Streams at %.0f fps for %.0f s each (server: %s; %s; %s)\n\n"
      "| streams | offered frames/s | served frames/s | raw step frames/s | served / raw | "
      "p50 ms | p99 ms | max ms | late | skipped | dropped | failed | mean batch | step ms | "
      "queue ms | RSS MiB | peak RSS MiB | server CPU ms/frame | outside step ms/frame | "
      "server switches/frame |\n"
      "|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|-"
      "--:|---:|\n",
      kFps, options.seconds, absl::StrJoin(server_args, " "), Placement(options),
      ConnectionsNote(options));
  for (const ServedRun& r : runs) {
    const double raw_n = raw_rate(r.streams);
    out += absl::StrFormat(
        "| %d | %.0f | %.0f | %.0f | %.2f | %.2f | %.2f | %.2f | %d | %d | %d | %d | %.1f | %.2f "
        "| %.2f | %.0f | %.0f | %.3f | %.3f | %.2f |\n",
        r.streams, r.offered_per_s(), r.served_per_s, raw_n, raw_n > 0 ? r.served_per_s / raw_n : 0,
        r.latency.Percentile(50), r.latency.Percentile(99), r.latency.Max(), r.late, r.skipped,
        r.dropped(), r.failed, r.mean_batch, r.mean_compute_ms, r.mean_queue_ms,
        r.memory.rss_kb / 1024.0, r.memory.hwm_kb / 1024.0, r.cpu_ms_per_frame,
        r.outside_step_ms_per_frame, r.switches_per_frame);
  }
  if (idle_memory.ok()) {
    out += absl::StrFormat("\nServer RSS with the model loaded, before any stream: %.0f MiB.\n",
                           idle_memory->rss_kb / 1024.0);
  }

  // 3. Hot reload.
  Reload reload;
  if (options.reload_streams > 0) {
    std::fprintf(stderr, "stream_bench: hot reload during %d streams\n", options.reload_streams);
    reload = RunReload(bench, models_dir, work + "/staging", options.reload_streams);
    const int failed = reload.run.failed + reload.failed_probes;
    if (!reload.write_error.empty()) error("writing version 2: " + reload.write_error);
    if (!reload.served) {
      error(absl::StrFormat("version 2 not served to a new stream within %.0f s", kReloadGiveUpS));
    }
    if (failed > 0) {
      error(absl::StrFormat("hot reload: %d failed RPCs (%s)", failed, reload.run.first_error));
    }
    const std::string written =
        options.reload_write_before
            ? absl::StrFormat("%.2f before the run, published by a rename (%.3f s) a third in",
                              reload.write_s, reload.publish_s)
            : absl::StrFormat("%.2f a third in, by the load generator's process", reload.write_s);
    out += absl::StrFormat(
        "\n### Hot reload during %d streams\n\n"
        "\"On the server\": the same frames' receipt-to-send time. `--reload-write before` "
        "(the default) writes version 2 before the run and renames it into the models folder, as "
        "a trainer elsewhere publishes one; `during` writes it on the load generator's core "
        "during the run.\n\n"
        "| write version (s) | served to a new stream after (s) | probe streams | failed RPCs | "
        "p99 steady ms (frames) | on the server | p99 swap ms (frames) | on the server | "
        "swap / steady | dropped |\n"
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n"
        "| %s | %s | %d | %d | %.2f (%d) | %.2f | %.2f (%d) | %.2f | %.2f | %d |\n",
        options.reload_streams, written,
        reload.served ? absl::StrFormat("%.2f", reload.served_after_s) : "never", reload.probes,
        failed, reload.steady_p99_ms, reload.steady_frames, reload.steady_server_p99_ms,
        reload.swap_p99_ms, reload.swap_frames, reload.swap_server_p99_ms,
        reload.steady_p99_ms > 0 ? reload.swap_p99_ms / reload.steady_p99_ms : 0.0,
        reload.run.dropped());
  }

  // Overload and recovery.
  std::vector<Overload> overloads;
  if (options.overload_streams != 0) {
    int base = options.overload_streams;
    if (base == kAutoOverload) {
      // The sustainable load: the most streams served with at most 1 % of
      // their frames dropped (late, skipped or missing; a noisy machine drops
      // a few at any load).
      base = 0;
      for (const ServedRun& r : runs) {
        if (r.failed == 0 && r.dropped() <= r.sent / 100) base = std::max(base, r.streams);
      }
    }
    if (base > 0) {
      for (const bool answer_all : {false, true}) {
        std::fprintf(stderr, "stream_bench: overload, %d then %d streams (%s)\n", 2 * base, base,
                     answer_all ? "answer all" : "skip late");
        overloads.push_back(RunOverload(bench, base, options.seconds, answer_all));
        if (overloads.back().failed > 0) error("overload: " + overloads.back().first_error);
      }
      out += absl::StrFormat(
          "\n### Overload: %d streams for %.0f s (twice %d, the most served above with <= 1 %% "
          "dropped), then %d "
          "for %.0f s more (%s)\n\n"
          "Answered frames by capture time (late: > %g frame periods, %.1f ms, after capture); "
          "\"skip late\" is the server's default (`--answer-deadline-periods` %g), \"answer all\" "
          "the sessions' QUEUE_POLICY_ANSWER_ALL (every frame answered in order, as before). "
          "\"On the server\": the same frames' receipt-to-send time "
          "(RetargetedFrame.server_latency_us); the rest of a frame's latency is spent before the "
          "server read it or after it sent the answer.\n\n"
          "| policy | overload p99 ms | on the server p99 ms | late | skipped | answered | "
          "next 1 s p99 ms | late | skipped | from 1 s after: p99 ms | late | skipped | "
          "answered |\n"
          "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n",
          2 * base, options.seconds, base, base, kAfterOverloadS, Placement(options),
          bench.stream.late_periods, LateMs(bench.stream), kDefaultAnswerDeadlinePeriods);
      for (const Overload& o : overloads) {
        out += absl::StrFormat(
            "| %s | %.2f | %.2f | %d | %d | %d | %.2f | %d | %d | %.2f | %d | %d | %d |\n",
            o.answer_all ? "answer all" : "skip late", o.during.latency.Percentile(99),
            o.during.server_latency.Percentile(99), o.during.late, o.during.skipped,
            o.during.answered, o.settling.latency.Percentile(99), o.settling.late,
            o.settling.skipped, o.after.latency.Percentile(99), o.after.late, o.after.skipped,
            o.after.answered);
      }
    } else {
      out += "\n### Overload\n\nNot run: no stream count above was served with <= 1 % "
             "dropped.\n";
    }
  }

  // CPU profile of the server.
  if (options.profile_streams > 0) {
    const int n = options.profile_streams;
    std::fprintf(stderr, "stream_bench: perf profile at %d streams\n", n);
    const std::string data = work + "/perf.data";
    std::string log;
    int perf_status = -1;
    const ServedRun run = RunStreams(bench, n, bench.stream, [&] {
      // The streams open within the first second; record the rest of the run.
      std::this_thread::sleep_for(std::chrono::seconds(1));
      perf_status = RunCommand(absl::StrFormat("perf record -F 999 -g -p %d -o %s -- sleep %.0f",
                                               bench.server->pid(), data,
                                               std::max(1.0, options.seconds - 2.0)),
                               &log);
    });
    out += absl::StrFormat("\n### CPU profile of the server at %d streams (%s)\n\n", n,
                           Placement(options));
    if (perf_status != 0) {
      out += "perf did not run (install Debian's linux-perf; as root or with "
             "kernel.perf_event_paranoid <= 1): " + log.substr(0, 300) + "\n";
    } else {
      std::string report;
      RunCommand("perf report --stdio --no-children --percent-limit 0.7 --sort dso,symbol -g none "
                 "-i " + data + " 2>/dev/null | grep -v '^#' | grep -v '^$' | sed 's/ *- *- *$//' | "
                 "cut -c1-150 | head -45",
                 &report);
      out += absl::StrFormat(
          "Served %.0f frames/s, p99 %.2f ms, %d dropped while recorded. Self time by shared "
          "object and symbol (`perf report --no-children --sort dso,symbol`, >= 0.7 %%):\n\n```\n%s```\n",
          run.served_per_s, run.latency.Percentile(99), run.dropped(), report);
    }
  }

  const int exit_status = bench.server->Stop();
  if (exit_status != 0) {
    error(absl::StrFormat("the server did not drain and exit 0 on SIGTERM (status %d):\n%s",
                          exit_status, FileTail(work + "/server.log")));
  }

  // 4. Thread settings.
  std::string sweep;
  if (options.sweep_streams > 0) {
    const int n = options.sweep_streams;
    sweep = absl::StrFormat(
        "\n### Thread settings (in-process step; %d served streams for %.0f s, a fresh server "
        "each)\n\n| torch threads | OpenBLAS threads | step ms batch 1 | step ms batch %d | "
        "served frames/s | p50 ms | p99 ms | dropped "
        "|\n|---:|---:|---:|---:|---:|---:|---:|---:|\n",
        n, options.seconds, n);
    for (const CpuThreads& threads :
         {CpuThreads{1, 1}, CpuThreads{1, 2}, CpuThreads{2, 1}, CpuThreads{2, 2}}) {
      std::fprintf(stderr, "stream_bench: threads torch %d, OpenBLAS %d\n", threads.torch_threads,
                   threads.blas_threads);
      ApplyCpuThreads(threads);
      const StepRate one = TimeNetworkStep(**model, rows, 1, min_s);
      const StepRate many = TimeNetworkStep(**model, rows, n, min_s);
      absl::StatusOr<std::unique_ptr<ServerProcess>> sweep_server =
          StartServer(options, ServerArgs(options, threads), models_dir, work + "/sweep.log");
      if (!sweep_server.ok()) {
        error("thread sweep: " + sweep_server.status().ToString());
        continue;
      }
      Bench fresh = bench;
      fresh.server = sweep_server->get();
      fresh.client.address = fresh.server->address();
      const ServedRun run = RunStreams(fresh, n, fresh.stream);
      if (run.failed > 0) error("thread sweep: " + run.first_error);
      if ((*sweep_server)->Stop() != 0) error("thread sweep: the server did not exit 0");
      const bool is_default = threads.torch_threads == options.threads.torch_threads &&
                              threads.blas_threads == options.threads.blas_threads;
      sweep += absl::StrFormat("| %d%s | %d%s | %.2f | %.2f | %.0f | %.2f | %.2f | %d |\n",
                               threads.torch_threads, is_default ? " (default)" : "",
                               threads.blas_threads, is_default ? " (default)" : "", one.median_ms,
                               many.median_ms, run.served_per_s, run.latency.Percentile(50),
                               run.latency.Percentile(99), run.dropped());
    }
    ApplyCpuThreads(options.threads);
    out += sweep;
  }

  // Targets.
  int clean = 0;
  for (const ServedRun& r : runs) {
    if (r.failed == 0 && r.dropped() == 0 && r.latency.Percentile(99) <= kP99TargetMs) {
      clean = std::max(clean, r.streams);
    }
  }
  // Saturation: the largest run whose served rate fell short of the offered one.
  const ServedRun* saturated = nullptr;
  for (const ServedRun& r : runs) {
    if (r.served_per_s < 0.95 * r.offered_per_s()) saturated = &r;
  }
  out += "\n### Targets\n\n";
  const int largest = *std::max_element(options.streams.begin(), options.streams.end());
  out += absl::StrFormat(
      "- %d concurrent 120 fps streams with p99 <= %.1f ms and no drops: "
      "largest clean run %d streams: %s\n",
      kStreamsTarget, kP99TargetMs, clean,
      clean >= kStreamsTarget || largest >= kStreamsTarget
          ? Verdict(clean >= kStreamsTarget)
          : absl::StrFormat("not measured (largest run %d streams)", largest));
  if (saturated != nullptr) {
    const double raw_n = raw_rate(saturated->streams);
    out += absl::StrFormat(
        "- served frames/s at saturation >= %.1f x raw batched step: %d streams served %.0f "
        "frames/s, raw step at batch %d %.0f frames/s, ratio %.2f: %s\n",
        kSaturationRatioTarget, saturated->streams, saturated->served_per_s, saturated->streams,
        raw_n, raw_n > 0 ? saturated->served_per_s / raw_n : 0.0,
        Verdict(raw_n > 0 && saturated->served_per_s >= kSaturationRatioTarget * raw_n));
  } else {
    out += "- saturation: not reached (every run was served at its offered rate)\n";
  }
  if (options.reload_streams > 0) {
    const bool met = reload.served && reload.served_after_s <= kReloadTargetS &&
                     reload.run.failed + reload.failed_probes == 0 &&
                     reload.swap_p99_ms <= kSwapP99Factor * reload.steady_p99_ms;
    out += absl::StrFormat(
        "- hot reload (during %d streams; the target is at %d) within %.0f s, 0 failed RPCs, "
        "p99 during the swap <= %.0f x steady: %s\n",
        options.reload_streams, kStreamsTarget, kReloadTargetS, kSwapP99Factor, Verdict(met));
  }
  for (const Overload& o : overloads) {
    if (o.answer_all) continue;
    const bool met = o.failed == 0 &&
                     o.during.latency.Percentile(99) <= kOverloadP99Periods * 1000.0 / kFps &&
                     o.after.late == 0 && o.after.answered > 0;
    out += absl::StrFormat(
        "- overload (%d streams, twice %d): p99 of answered frames <= %g frame periods, and 0 late "
        "from 1 s after the load falls back: %s\n",
        2 * o.base, o.base, kOverloadP99Periods, Verdict(met));
  }

  std::fputs(out.c_str(), stdout);
  std::fflush(stdout);
  if (!options.markdown.empty()) {
    std::ofstream file(options.markdown);
    file << out;
    if (!file) error("cannot write " + options.markdown);
  }
  work_dir.keep = errors != 0;
  if (work_dir.keep) {
    std::fprintf(stderr, "stream_bench: %d errors; files kept in %s\n", errors, work.c_str());
  }
  return errors == 0 ? 0 : 1;
}

}  // namespace
}  // namespace retarget::bench

int main(int argc, char** argv) { return retarget::bench::Main(argc, argv); }
