# GPU variant of deployment.yaml: the CUDA image (deploy/Dockerfile.cuda), one GPU per
# pod. Apply instead of deployment.yaml (same name, so the Service and HPA apply as they are).
apiVersion: apps/v1
kind: Deployment
metadata:
  name: retarget-server
  labels: {app.kubernetes.io/name: retarget, app.kubernetes.io/component: server}
spec:
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: retarget, app.kubernetes.io/component: server}
  template:
    metadata:
      labels: {app.kubernetes.io/name: retarget, app.kubernetes.io/component: server}
    spec:
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
      tolerations:
        - {key: nvidia.com/gpu, operator: Exists, effect: NoSchedule}
      initContainers:
        - name: seed-models
          image: retarget:cuda
          command: ["sh", "-c", "cp -Rn /models/. /seed/"]
          volumeMounts:
            - {name: models, mountPath: /seed}
      containers:
        - name: server
          image: retarget:cuda
          command: ["retarget-server", "--models", "/models", "--listen", "0.0.0.0:50051",
                    "--metrics-listen", "0.0.0.0:9464", "--grace-s", "20", "--poll-ms", "1000",
                    "--device", "cuda", "--max-batch", "256"]
          env:
            - {name: OPENBLAS_NUM_THREADS, value: "2"}
            - {name: OMP_NUM_THREADS, value: "1"}
          ports:
            - {name: grpc, containerPort: 50051, protocol: TCP}
            - {name: metrics, containerPort: 9464, protocol: TCP}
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
            requests: {cpu: "2", memory: 4Gi, nvidia.com/gpu: 1}
            limits: {memory: 8Gi, nvidia.com/gpu: 1}
          volumeMounts:
            - {name: models, mountPath: /models}
      volumes:
        - name: models
          persistentVolumeClaim: {claimName: retarget-models}
