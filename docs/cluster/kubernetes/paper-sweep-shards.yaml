# The shards of the sweep scenarios/paper-sweep.ron as a Kubernetes Indexed Job: pod i
# (JOB_COMPLETION_INDEX = i, set by Kubernetes) does shard i of `--shards`, which must
# equal `completions`, and writes its files into /data/paper-sweep/shards on the shared
# volume. A pod that fails is retried (backoffLimitPerIndex) and leaves no half file; a
# shard run twice writes the same bytes. When the Job is complete, apply
# paper-sweep-merge.yaml (run.sh does both).
#
# The image must hold the `formation` binary on its PATH and the repository's scenarios
# under /opt/formation/scenarios (see Dockerfile beside this file).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: paper-sweep-data
spec:
  accessModes: ["ReadWriteMany"]
  resources:
    requests:
      storage: 2Gi
---
apiVersion: batch/v1
kind: Job
metadata:
  name: paper-sweep-shards
spec:
  completionMode: Indexed
  completions: 8
  parallelism: 8
  backoffLimitPerIndex: 2
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: formation:latest
          command: ["formation", "montecarlo", "/opt/formation/scenarios/paper-sweep.ron", "--runs", "1000", "--seed", "0", "--threads", "2", "--shards", "8", "--out", "/data/paper-sweep/shards"]
          resources:
            requests:
              cpu: "2"
              memory: 512Mi
            limits:
              memory: 1Gi
          volumeMounts:
            - name: data
              mountPath: /data
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: paper-sweep-data
