# Models: written by the trainer Job, read (hot-loaded) by every server pod.
# ReadWriteMany: all server replicas and the trainer mount it at once (NFS, CephFS,
# EFS, Filestore, Azure Files ...). Set storageClassName to such a class.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: retarget-models
  labels: {app.kubernetes.io/name: retarget, app.kubernetes.io/component: models}
spec:
  accessModes: [ReadWriteMany]
  resources:
    requests:
      storage: 10Gi
---
# Training data (motion capture, never in the image): filled by you, read by the Job.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: retarget-data
  labels: {app.kubernetes.io/name: retarget, app.kubernetes.io/component: data}
spec:
  accessModes: [ReadOnlyMany]
  resources:
    requests:
      storage: 20Gi
