# Workers: scale with `kubectl -n farm scale deployment/farm-worker --replicas=N`. One label
# thread per requested core; on SIGTERM (scale-down, eviction) a worker hands its lease back.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: farm-worker
  namespace: farm
spec:
  replicas: 4
  selector:
    matchLabels:
      app.kubernetes.io/name: farm
      app.kubernetes.io/component: worker
  template:
    metadata:
      labels:
        app.kubernetes.io/name: farm
        app.kubernetes.io/component: worker
    spec:
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      containers:
        - name: worker
          image: farm
          args:
            - worker
            - --coordinator=http://farm-coordinator:7070
            - --threads=1
            - --give-up-s=300
          env:
            - name: FARM_WORKER_TOKEN
              valueFrom:
                secretKeyRef:
                  name: farm-token
                  key: worker
            - name: LP_NUM_THREADS
              value: "1"
            - name: RUST_LOG
              value: info
          resources:
            requests:
              cpu: "1"
              memory: 2Gi
            limits:
              memory: 4Gi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: farm-data
