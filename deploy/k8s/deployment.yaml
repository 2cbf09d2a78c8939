# The retargeting server (CPU image, deploy/Dockerfile). GPU variant: deployment-gpu.yaml.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: retarget-server
  labels: {app.kubernetes.io/name: retarget, app.kubernetes.io/component: server}
spec:
  replicas: 2
  selector:
    matchLabels: {app.kubernetes.io/name: retarget, app.kubernetes.io/component: server}
  template:
    metadata:
      labels: {app.kubernetes.io/name: retarget, app.kubernetes.io/component: server}
    spec:
      # Longer than --grace-s: the server drains open streams, then exits 0.
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      initContainers:
        # The PVC hides the image's /models: seed it with the image's default model
        # once (cp -n never overwrites what the trainer wrote).
        - name: seed-models
          image: retarget:latest
          command: ["sh", "-c", "cp -Rn /models/. /seed/"]
          volumeMounts:
            - {name: models, mountPath: /seed}
      containers:
        - name: server
          image: retarget:latest
          command: ["retarget-server", "--models", "/models", "--listen", "0.0.0.0:50051",
                    "--metrics-listen", "0.0.0.0:9464", "--grace-s", "20", "--poll-ms", "1000"]
          env:
            # OpenBLAS threads = the CPUs requested (torch itself steps with one thread).
            - {name: OPENBLAS_NUM_THREADS, value: "2"}
            - {name: OMP_NUM_THREADS, value: "1"}
          ports:
            - {name: grpc, containerPort: 50051, protocol: TCP}
            - {name: metrics, containerPort: 9464, protocol: TCP}
          # Native gRPC probes (Kubernetes >= 1.24) on grpc.health.v1: the server reports
          # SERVING once a model version is READY, NOT_SERVING while draining.
          startupProbe:
            grpc: {port: 50051, service: retarget.v1.Retargeter}
            periodSeconds: 5
            failureThreshold: 60
          readinessProbe:
            grpc: {port: 50051, service: retarget.v1.Retargeter}
            periodSeconds: 5
            failureThreshold: 2
          livenessProbe:
            grpc: {port: 50051, service: retarget.v1.Retargeter}
            periodSeconds: 10
            failureThreshold: 6
          resources:
            requests: {cpu: "2", memory: 2Gi}
            limits: {memory: 4Gi}
          volumeMounts:
            - {name: models, mountPath: /models}
      volumes:
        - name: models
          persistentVolumeClaim: {claimName: retarget-models}
