# Datasets in S3 instead of the shared volume: the job's `out` is an s3:// prefix; the
# coordinator and the workers get the AWS_* variables from the farm-s3 Secret; workers stage
# each shard in an emptyDir (TMPDIR) before uploading it, so they need no shared volume.
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../../base
  - s3-secret.yaml
patches:
  - target:
      kind: StatefulSet
      name: farm-coordinator
    patch: |-
      - op: add
        path: /spec/template/spec/containers/0/envFrom
        value:
          - secretRef:
              name: farm-s3
      # Jobs may write under this bucket prefix (replacing the base's /data root).
      - op: replace
        path: /spec/template/spec/containers/0/args/7
        value: --allow-out=s3://farm-datasets
  - target:
      kind: Deployment
      name: farm-worker
    patch: |-
      - op: add
        path: /spec/template/spec/containers/0/envFrom
        value:
          - secretRef:
              name: farm-s3
      - op: add
        path: /spec/template/spec/containers/0/env/-
        value:
          name: TMPDIR
          value: /scratch
      - op: replace
        path: /spec/template/spec/containers/0/volumeMounts
        value:
          - name: scratch
            mountPath: /scratch
      - op: replace
        path: /spec/template/spec/volumes
        value:
          - name: scratch
            emptyDir:
              sizeLimit: 2Gi
  - target:
      kind: ConfigMap
      name: farm-job
    patch: |-
      - op: replace
        path: /data/job.toml
        value: |
          out = "s3://farm-datasets/thesis-v1"
          preset = "thesis"
          seed = 1
          [shards]
          scenarios_per_shard = 64
          [tasks]
          scenes_per_task = 4
          lease_s = 120.0
          max_failures = 3
