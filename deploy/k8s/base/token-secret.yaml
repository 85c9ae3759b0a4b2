# The bearer token every RPC carries. Replace the value before applying, e.g.
#   kubectl -n farm create secret generic farm-token --from-literal=token="$(openssl rand -hex 32)"
apiVersion: v1
kind: Secret
metadata:
  name: farm-token
  namespace: farm
type: Opaque
stringData:
  token: replace-me-with-a-long-random-string
