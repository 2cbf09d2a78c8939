# One host: the server, and the trainer as a one-shot job writing into the same models
# volume (the running server hot-loads each new version).
#   docker compose -f deploy/compose.yaml up -d server
#   docker compose -f deploy/compose.yaml run --rm train
# (podman-compose reads it too; deploy/README.md has the podman commands run here.)
# The image: deploy/build-image.sh (podman) or `docker build -f deploy/Dockerfile -t retarget:latest .`
name: retarget
services:
  server:
    image: retarget:latest
    # The image's command: retarget-server --models /models --listen 0.0.0.0:50051
    #   --metrics-listen 0.0.0.0:9464 --grace-s 10; SIGTERM drains, then exit 0.
    ports:
      - "50051:50051"
      - "9464:9464"
    volumes:
      - models:/models
    environment:
      OPENBLAS_NUM_THREADS: "2"
      OMP_NUM_THREADS: "1"
    stop_grace_period: 30s
    restart: unless-stopped
  train:
    image: retarget:latest
    profiles: [train]   # not started by `up`; `run --rm train` runs it once
    command: ["retarget-train", "--config", "/config/train.json", "--data", "/data",
              "--out", "/models"]
    volumes:
      - models:/models
      # RETARGET_DATA: a folder of per-character BVH clips (build/data/mixamo after a build).
      - ${RETARGET_DATA:-../build/data/mixamo}:/data:ro
      - ${RETARGET_TRAIN_CONFIG:-../configs/cpu.json}:/config/train.json:ro
    environment:
      OPENBLAS_NUM_THREADS: "2"
      OMP_NUM_THREADS: "1"
    restart: "no"
volumes:
  # Filled from the image's /models (the default model) on first use.
  models: {}
