# Shared dataset volume: workers write shards under temporary names, the coordinator renames
# them into place, so both must see the same file system (ReadWriteMany).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: farm-data
  namespace: farm
spec:
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 200Gi
