# Scale servers on CPU (the batched inference thread and OpenBLAS). New replicas take
# new streams only; open streams stay where they are (see deploy/README.md).
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: retarget-server
  labels: {app.kubernetes.io/name: retarget, app.kubernetes.io/component: server}
spec:
  scaleTargetRef: {apiVersion: apps/v1, kind: Deployment, name: retarget-server}
  minReplicas: 2
  maxReplicas: 10
  metrics:
    - type: Resource
      resource:
        name: cpu
        target: {type: Utilization, averageUtilization: 70}
  behavior:
    # Scaling down ends pods, and with them their streams (after the drain): go slowly.
    scaleDown:
      stabilizationWindowSeconds: 600
      policies:
        - {type: Pods, value: 1, periodSeconds: 120}
