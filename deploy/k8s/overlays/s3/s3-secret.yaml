# S3 credentials and endpoint, read by the coordinator (publishing, manifest) and the workers
# (uploads) as the standard AWS_* variables. Replace the values, or create the Secret from your
# secret manager; for MinIO / Ceph / another S3-compatible server set AWS_ENDPOINT_URL (and
# AWS_ALLOW_HTTP: "true" only for a plain-HTTP endpoint inside the cluster).
apiVersion: v1
kind: Secret
metadata:
  name: farm-s3
  namespace: farm
type: Opaque
stringData:
  AWS_ACCESS_KEY_ID: replace-me
  AWS_SECRET_ACCESS_KEY: replace-me
  AWS_REGION: us-east-1
