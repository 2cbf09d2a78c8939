# One training run: writes MODELS/<model_name>/<next version>/ into the models PVC,
# which every server pod hot-loads (new streams get it; open ones keep theirs).
# Re-running with the same config resumes from the newest version.
apiVersion: v1
kind: ConfigMap
metadata:
  name: retarget-train-config
  labels: {app.kubernetes.io/name: retarget, app.kubernetes.io/component: trainer}
data:
  # configs/cpu.json of the repository (2 x 128 GRU, 2,500 steps, about half an hour on 2 cores).
  train.json: |
    {
      "model_name": "nkn-cpu", "hidden_size": 128, "layers": 2, "dropout": 0.1,
      "learning_rate": 0.001, "warmup_steps": 100, "adam_beta1": 0.5, "adam_beta2": 0.999, "grad_clip": 25,
      "batch_size": 16, "window": 60, "steps": 2500, "lambda": 10, "omega": 0.01,
      "adversarial_weight": 0.001, "identity_weight": 1, "same_skeleton_probability": 0.2,
      "loss_reduction": "element",
      "n": 2, "weighted_joints": ["Hips", "Head", "LeftHand", "RightHand", "LeftToeBase", "RightToeBase"],
      "characters": ["Aj", "BigVegas", "Goblin_m", "Kaya", "Mremireh_m", "Vampire_m"],
      "held_out_characters": [], "held_out_motions": [], "fps": 60, "seed": 1,
      "device": "cpu", "checkpoint_interval": 500, "log_interval": 50, "threads": 1,
      "validation_windows": 64, "validation_window": 120
    }
---
apiVersion: batch/v1
kind: Job
metadata:
  name: retarget-train
  labels: {app.kubernetes.io/name: retarget, app.kubernetes.io/component: trainer}
spec:
  backoffLimit: 1
  ttlSecondsAfterFinished: 86400
  template:
    metadata:
      labels: {app.kubernetes.io/name: retarget, app.kubernetes.io/component: trainer}
    spec:
      restartPolicy: Never
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      containers:
        - name: train
          image: retarget:latest
          command: ["retarget-train", "--config", "/config/train.json", "--data", "/data/mixamo",
                    "--out", "/models"]
          env:
            - {name: OPENBLAS_NUM_THREADS, value: "2"}
            - {name: OMP_NUM_THREADS, value: "1"}
          resources:
            requests: {cpu: "2", memory: 4Gi}
            limits: {memory: 8Gi}
          volumeMounts:
            - {name: models, mountPath: /models}
            - {name: data, mountPath: /data, readOnly: true}
            - {name: config, mountPath: /config, readOnly: true}
      volumes:
        - name: models
          persistentVolumeClaim: {claimName: retarget-models}
        - name: data
          persistentVolumeClaim: {claimName: retarget-data, readOnly: true}
        - name: config
          configMap: {name: retarget-train-config}
