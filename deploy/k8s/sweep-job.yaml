# A sweep as a Kubernetes Indexed Job: 4 pods, each flying one shard (JOB_COMPLETION_INDEX of
# JOB_COMPLETIONS), all writing into one shared volume; then the merge, as a second Job started
# once this one has succeeded:
#   kubectl apply -f deploy/k8s/sweep-job.yaml
#   kubectl wait --for=condition=complete job/wind-sweep --timeout=2h
#   kubectl apply -f deploy/k8s/sweep-merge-job.yaml
# The image holds the wind-driver binary and the config/ folder (see docs/sweeps.md); the
# claim `wind-sweep-out` must be ReadWriteMany (NFS, CephFS, EFS ...) so every pod sees it.
apiVersion: batch/v1
kind: Job
metadata:
  name: wind-sweep
spec:
  completionMode: Indexed
  completions: 4          # the number of shards: keep JOB_COMPLETIONS below equal to it
  parallelism: 4
  backoffLimitPerIndex: 2 # a failed shard is retried alone; its rerun resumes its own table
  maxFailedIndexes: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: sweep
          image: wind-driver:latest
          workingDir: /opt/wind-driver
          command: ["wind-driver", "sweep", "config/sweeps/forest.toml", "--out", "/out/forest", "--jobs", "1"]
          env:
            - name: JOB_COMPLETIONS
              value: "4"
          resources:
            requests: { cpu: "1", memory: 256Mi }
            limits: { cpu: "1", memory: 512Mi }
          volumeMounts:
            - { name: out, mountPath: /out }
      volumes:
        - name: out
          persistentVolumeClaim: { claimName: wind-sweep-out }
