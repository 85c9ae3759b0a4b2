apiVersion: batch/v1
kind: Job
metadata:
  name: farm-workers
  namespace: farm
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimit: 16
  template:
    metadata:
      labels:
        app.kubernetes.io/name: farm
        app.kubernetes.io/component: worker
    spec:
      restartPolicy: OnFailure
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
            - --give-up-s=120
          env:
            - name: FARM_WORKER_TOKEN
              valueFrom:
                secretKeyRef:
                  name: farm-token
                  key: worker
            - name: LP_NUM_THREADS
              value: "1"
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
