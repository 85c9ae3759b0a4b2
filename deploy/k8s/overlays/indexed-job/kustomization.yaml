# Workers as an Indexed Job instead of a Deployment: N pods that exit when the coordinator is
# gone for good (`--give-up-s`), for batch clusters that schedule Jobs, not Deployments.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../../base
  - worker-job.yaml
patches:
  - target:
      kind: Deployment
      name: farm-worker
    patch: |-
      $patch: delete
      apiVersion: apps/v1
      kind: Deployment
      metadata:
        name: farm-worker
