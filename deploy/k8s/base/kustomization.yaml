# The farm on Kubernetes: `kubectl apply -k deploy/k8s/base` (or an overlay).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
namespace: farm
resources:
  - namespace.yaml
  - token-secret.yaml
  - job-configmap.yaml
  - data-pvc.yaml
  - coordinator-service.yaml
  - coordinator-statefulset.yaml
  - worker-deployment.yaml
  - submit-job.yaml
images:
  - name: farm
    newName: farm
    newTag: "0.1.0"
