apiVersion: v1
kind: Service
metadata:
  name: farm-coordinator
  namespace: farm
  labels:
    app.kubernetes.io/name: farm
    app.kubernetes.io/component: coordinator
spec:
  selector:
    app.kubernetes.io/name: farm
    app.kubernetes.io/component: coordinator
  ports:
    - name: grpc
      port: 7070
      targetPort: grpc
    - name: metrics
      port: 9090
      targetPort: metrics
