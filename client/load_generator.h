// N paced live streams at once, from one thread: gRPC's asynchronous API on one
// completion queue, so the load generator costs one core however many streams
// it drives. (A thread or two per stream, as before, competed with the server it
// measured on the same cores and could not be pinned away from it.) Each stream
// is on its own connection, as capture stations would be, unless asked otherwise.
#pragma once

#include <vector>

#include "client/retarget_client.h"

namespace retarget {

// Connects `connections` clients (connection_id * 1000 + c; 0 or more than
// `streams`: one per stream), then runs `streams` Stream calls together,
// stream i on connection i % connections: each opens its session, then sends
// its frames paced from its own SessionOpened (frame i at open + i / fps; a
// frame whose slot passes while the previous write is still in flight is
// written right after it, late). Reports in stream order, as
// RetargetClient::Stream's; only stream 0 keeps its answers (when
// stream.keep_frames).
//
// One connection per stream is a capture station per performer; a stage
// whose performers all come from one machine sends them over one channel
// (HTTP/2 multiplexes the streams), and the server then reads and writes
// several streams' frames per system call (docs/BENCHMARKS.md).
//
// `stage`: the streams are the performers of one StreamStage call instead
// (one connection; every performer's frame of a tick in one message, their
// answers in one back; `connections` is not read): a mocap system sending
// all its subjects' poses of each frame together.
std::vector<StreamReport> RunConcurrentStreams(const ClientOptions& options,
                                               const StreamOptions& stream, int streams,
                                               int connections = 0, bool stage = false);

}  // namespace retarget
