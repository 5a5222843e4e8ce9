# Sharded curation as a Kubernetes Indexed Job — the same work units as `primereach slurm curate`
# (README, "On a cluster"). NOT TESTED HERE: this project's tests run Slurm, not Kubernetes.
#
# Each pod curates shard $JOB_COMPLETION_INDEX of 4 into /data/shards/<index>; a pod that dies is
# restarted by the Job (backoffLimitPerIndex) and redoes only its unfinished recordings, because
# every recording is an atomic unit skipped when complete for the same binary and options.
# When the Job has completed, run the merge Job below (kubectl wait, or your workflow engine).
#   kubectl apply -f k8s-curate-indexed-job.yaml            # the shards
#   kubectl wait --for=condition=complete job/primereach-curate --timeout=24h
#   kubectl apply -f k8s-curate-indexed-job.yaml -l part=merge   (or apply the second document)
# The image is yours: Debian with `scripts/install-deps.sh` run and primereach built; /data is a
# shared volume (ReadWriteMany) holding the recordings and the outputs.
apiVersion: batch/v1
kind: Job
metadata:
  name: primereach-curate
  labels: {part: shards}
spec:
  completionMode: Indexed
  completions: 4          # N shards
  parallelism: 4
  backoffLimitPerIndex: 2 # like slurm curate --retries 2 (Kubernetes >= 1.28)
  maxFailedIndexes: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: curate
          image: your-registry/primereach:latest
          command: ["/bin/sh", "-c"]
          args:
            - >-
              exec primereach curate --format adt /data/recordings/*
              --shard ${JOB_COMPLETION_INDEX}/4 --out /data/shards/${JOB_COMPLETION_INDEX} --threads 1
          resources:
            requests: {cpu: "1", memory: 2Gi}
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: primereach-data}
---
apiVersion: batch/v1
kind: Job
metadata:
  name: primereach-merge
  labels: {part: merge}
spec:
  backoffLimit: 1
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: your-registry/primereach:latest
          command: ["/bin/sh", "-c"]
          # Exit 65 names a recording that is missing, doubled or made with other options.
          args: ["exec primereach merge /data/shards/0 /data/shards/1 /data/shards/2 /data/shards/3 --out /data/dataset"]
          volumeMounts:
            - {name: data, mountPath: /data}
      volumes:
        - name: data
          persistentVolumeClaim: {claimName: primereach-data}
