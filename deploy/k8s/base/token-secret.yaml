# Two credentials: operators (submit, cancel, status) and workers (register, lease, heartbeat,
# complete, fail) hold different tokens, so a worker machine cannot submit or cancel. Replace
# both values before applying, e.g.
#   kubectl -n farm create secret generic farm-token \
#     --from-literal=operator="$(openssl rand -hex 32)" --from-literal=worker="$(openssl rand -hex 32)"
apiVersion: v1
kind: Secret
metadata:
  name: farm-token
  namespace: farm
type: Opaque
stringData:
  operator: replace-me-with-a-long-random-string
  worker: replace-me-with-another-long-random-string
