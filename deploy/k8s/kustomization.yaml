# kubectl apply -k deploy/k8s      (CPU servers; for GPUs see deployment-gpu.yaml)
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - pvc.yaml
  - deployment.yaml
  - service.yaml
  - hpa.yaml
