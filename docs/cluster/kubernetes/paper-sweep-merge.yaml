# The merge step of paper-sweep-shards.yaml, applied once that Job is complete: checks
# that every shard is there once and of one study (else exit status 2 and nothing
# written), then writes /data/paper-sweep/runs.csv, summary.json and sweep.csv (byte for
# byte as one process would) and the pictures.
apiVersion: batch/v1
kind: Job
metadata:
  name: paper-sweep-merge
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: formation:latest
          command: ["formation", "montecarlo", "merge", "/data/paper-sweep", "/data/paper-sweep/shards"]
          resources:
            requests:
              cpu: "1"
              memory: 1Gi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: paper-sweep-data
