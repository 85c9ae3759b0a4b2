# Workers on NVIDIA nodes render with EGL (the NVIDIA driver's EGL, not Mesa's surfaceless one).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../../base
patches:
  - target:
      kind: Deployment
      name: farm-worker
    patch: |-
      - op: add
        path: /spec/template/spec/nodeSelector
        value:
          nvidia.com/gpu.present: "true"
      - op: add
        path: /spec/template/spec/containers/0/resources/limits/nvidia.com~1gpu
        value: 1
      - op: add
        path: /spec/template/spec/containers/0/env/-
        value:
          name: FARM_EGL_DEFAULT_DISPLAY
          value: "1"
      - op: add
        path: /spec/template/spec/containers/0/env/-
        value:
          name: NVIDIA_DRIVER_CAPABILITIES
          value: graphics,utility
  - target:
      kind: ConfigMap
      name: farm-job
    patch: |-
      - op: replace
        path: /data/job.toml
        value: |
          out = "/data/datasets/thesis-v1-egl"
          preset = "thesis"
          seed = 1
          [render]
          backend = "egl"
          [shards]
          scenarios_per_shard = 64
          [tasks]
          scenes_per_task = 4
          lease_s = 120.0
          max_failures = 3
