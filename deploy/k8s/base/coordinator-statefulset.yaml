# One coordinator: its SQLite state is on its own volume, so a rescheduled pod resumes the job.
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: farm-coordinator
  namespace: farm
spec:
  replicas: 1
  serviceName: farm-coordinator
  selector:
    matchLabels:
      app.kubernetes.io/name: farm
      app.kubernetes.io/component: coordinator
  template:
    metadata:
      labels:
        app.kubernetes.io/name: farm
        app.kubernetes.io/component: coordinator
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "9090"
        prometheus.io/path: /metrics
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        fsGroup: 10001
      containers:
        - name: coordinator
          image: farm
          args:
            - coordinator
            - --listen=0.0.0.0:7070
            - --state=/var/lib/farm/state
            # Scraped by Prometheus inside the cluster; restrict it with a NetworkPolicy.
            - --metrics=0.0.0.0:9090
            - --metrics-public
            # The web console stays on the pod's loopback (it takes the operator token):
            # kubectl -n farm port-forward pod/farm-coordinator-0 8080, then
            # http://localhost:8080/console.
            - --console=127.0.0.1:8080
            - --operator-token-file=/etc/farm/token/operator
            - --worker-token-file=/etc/farm/token/worker
            # Jobs may write under the shared data volume only.
            - --allow-out=/data
          env:
            - name: RUST_LOG
              value: info
          ports:
            - name: grpc
              containerPort: 7070
            - name: metrics
              containerPort: 9090
          readinessProbe:
            grpc:
              port: 7070
              service: farm.coordinator.v1.Coordinator
            periodSeconds: 5
          livenessProbe:
            grpc:
              port: 7070
              service: farm.coordinator.v1.Coordinator
            initialDelaySeconds: 10
            periodSeconds: 20
            failureThreshold: 3
          resources:
            requests:
              cpu: "1"
              memory: 1Gi
            limits:
              memory: 4Gi
          volumeMounts:
            - name: state
              mountPath: /var/lib/farm/state
            - name: data
              mountPath: /data
            - name: token
              mountPath: /etc/farm/token
              readOnly: true
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: farm-data
        - name: token
          secret:
            secretName: farm-token
  volumeClaimTemplates:
    - metadata:
        name: state
      spec:
        accessModes: ["ReadWriteOnce"]
        resources:
          requests:
            storage: 2Gi
