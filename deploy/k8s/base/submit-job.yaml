# Submits the ConfigMap's job spec once the coordinator answers; `--resume` makes it idempotent.
apiVersion: batch/v1
kind: Job
metadata:
  name: farm-submit
  namespace: farm
spec:
  backoffLimit: 20
  template:
    spec:
      restartPolicy: OnFailure
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
      containers:
        - name: submit
          image: farm
          args:
            - submit
            - /etc/farm/job/job.toml
            - --coordinator=http://farm-coordinator:7070
            - --resume
          env:
            - name: FARM_OPERATOR_TOKEN
              valueFrom:
                secretKeyRef:
                  name: farm-token
                  key: operator
          resources:
            requests:
              cpu: 100m
              memory: 128Mi
          volumeMounts:
            - name: job
              mountPath: /etc/farm/job
              readOnly: true
      volumes:
        - name: job
          configMap:
            name: farm-job
