# The job spec (farm's TOML format, README "Jobs on a cluster"); `out` is on the shared volume.
apiVersion: v1
kind: ConfigMap
metadata:
  name: farm-job
  namespace: farm
data:
  job.toml: |
    out = "/data/datasets/thesis-v1"
    preset = "thesis"
    seed = 1
    [shards]
    scenarios_per_shard = 64
    [tasks]
    scenes_per_task = 4
    lease_s = 120.0
    max_failures = 3
