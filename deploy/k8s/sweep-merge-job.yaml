# The merge of deploy/k8s/sweep-job.yaml's shards, once that Job is complete:
# /out/forest/runs.csv, summary.csv and summary.png, as one process would have written them.
apiVersion: batch/v1
kind: Job
metadata:
  name: wind-sweep-merge
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: wind-driver:latest
          command: ["wind-driver", "sweep", "merge", "/out/forest", "--out", "/out/forest"]
          volumeMounts:
            - { name: out, mountPath: /out }
      volumes:
        - name: out
          persistentVolumeClaim: { claimName: wind-sweep-out }
