# gRPC on 50051 (HTTP/2 cleartext; h2c tells L7 proxies and meshes to balance per call),
# Prometheus text on 9464. A stream's hidden state lives on the pod that opened it: see
# deploy/README.md, "Load balancing".
apiVersion: v1
kind: Service
metadata:
  name: retarget-server
  labels: {app.kubernetes.io/name: retarget, app.kubernetes.io/component: server}
spec:
  selector: {app.kubernetes.io/name: retarget, app.kubernetes.io/component: server}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc, appProtocol: kubernetes.io/h2c}
    - {name: metrics, port: 9464, targetPort: metrics}
---
# Headless: one DNS record per ready pod, for client-side balancing
# (grpc "dns:///retarget-server-headless:50051" with round_robin).
apiVersion: v1
kind: Service
metadata:
  name: retarget-server-headless
  labels: {app.kubernetes.io/name: retarget, app.kubernetes.io/component: server}
spec:
  clusterIP: None
  selector: {app.kubernetes.io/name: retarget, app.kubernetes.io/component: server}
  ports:
    - {name: grpc, port: 50051, targetPort: grpc, appProtocol: kubernetes.io/h2c}
