# The retarget server, client and trainer on Debian 12 (CPU; LibTorch from Debian).
# Build from the repository root (deploy/README notes: podman here, docker elsewhere):
#   podman build --format docker --pull=never -f deploy/Dockerfile \
#       -v "$HOME/.cache/retarget-image-ccache:/ccache" -t retarget:latest .
# (--format docker keeps the HEALTHCHECK; -v is optional: a compiler cache for the build.)
# Keep in step with deploy/Dockerfile.cuda.

# ---- build stage: -dev packages, then the sources ----------------------------
FROM debian:bookworm AS build
# The package list lives in scripts/install-deps.sh; this layer is reused until it
# changes (the sources are copied after it).
COPY scripts/install-deps.sh /src/scripts/install-deps.sh
RUN /src/scripts/install-deps.sh build && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY CMakeLists.txt CMakePresets.json /src/
COPY proto /src/proto
COPY model /src/model
COPY client /src/client
COPY server /src/server
# ccache: `podman build -v DIR:/ccache` keeps objects between image builds (without the
# volume /ccache is an empty folder of the stage and costs nothing). The project's CMake
# sets CCACHE_BASEDIR to /src and maps it away in debug info, so objects of a host build
# of the same sources (any checkout path) hit here too when the host runs this image's
# Debian point release (the system headers are hashed: a 12.11 host and a 12.15 image
# share nothing): deploy/build-image.sh mounts the host's own cache.
ARG CCACHE_MAXSIZE=5.0G
ENV CCACHE_DIR=/ccache CCACHE_MAXSIZE=$CCACHE_MAXSIZE
RUN export CCACHE_STATSLOG=/tmp/ccache-stats.log \
 && cmake --preset default -DRETARGET_BUILD_TESTS=OFF > /dev/null \
 && cmake --build --preset default --target retarget-server retarget-server-main retarget-client retarget-train \
 && (ccache --show-log-stats 2>/dev/null | grep -E "Hits|Misses" || true) \
 && mkdir -p /out/bin \
 && cp build/bin/retarget-server build/bin/retarget-server-main build/bin/retarget-client build/bin/retarget-train /out/bin/ \
 && strip --strip-debug /out/bin/*

# ---- the default model (models/ of the repository, when it has one) ----------
FROM debian:bookworm AS models
# `model[s]` matches nothing (and copies nothing) while the repository has no models/.
COPY deploy/models-README.txt model[s] /models/
RUN rm -f /models/models-README.txt

# ---- runtime stage: runtime libraries only (the binaries come last) ----------
FROM debian:bookworm AS runtime
COPY scripts/install-deps.sh /tmp/install-deps.sh
RUN /tmp/install-deps.sh runtime && rm -rf /var/lib/apt/lists/* /tmp/install-deps.sh
# uid and gid 10001 (runAsUser/runAsGroup/fsGroup in deploy/k8s).
RUN groupadd --system --gid 10001 retarget \
 && useradd --system --uid 10001 --gid 10001 --home-dir /nonexistent --no-create-home \
      --shell /usr/sbin/nologin retarget \
 && mkdir -p /models && chown retarget:retarget /models
COPY --from=models --chown=retarget:retarget /models/ /models/
# The server steps torch with one thread (server/step_batcher.cc) and lets OpenBLAS
# use its own: keep OpenBLAS to the CPUs the container is given (override with -e).
ENV OPENBLAS_NUM_THREADS=2 OMP_NUM_THREADS=1
USER retarget
VOLUME /models
EXPOSE 50051 9464
# grpc.health.v1 answers NOT_SERVING until a model is loaded; the client exits non-zero then.
HEALTHCHECK --interval=10s --timeout=5s --start-period=30s --retries=3 \
  CMD ["retarget-client", "--server", "127.0.0.1:50051", "health"]
# Exec form: the server is PID 1 and gets SIGTERM itself (it drains for --grace-s, exits 0).
STOPSIGNAL SIGTERM
CMD ["retarget-server", "--models", "/models", "--listen", "0.0.0.0:50051", \
     "--metrics-listen", "0.0.0.0:9464", "--grace-s", "10"]

# ---- the image with binaries built outside: --target prebuilt ----------------
# (deploy/build-image.sh --prebuilt DIR stages them in deploy/prebuilt.) CI's path:
# its host build made these binaries minutes before, and the build stage cannot reuse
# that build's objects when the host is on another Debian point release (the libc
# headers differ, so every ccache hash does): compiling again costs ~20 cold minutes.
FROM runtime AS prebuilt
COPY deploy/prebuilt/ /usr/local/bin/

# ---- the image (the default target, last): binaries of the build stage -------
FROM runtime
COPY --from=build /out/bin/ /usr/local/bin/
