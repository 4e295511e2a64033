# One psac sweep trial per pod, as a Kubernetes Indexed Job: pod i runs trial i
# (JOB_COMPLETION_INDEX). Before applying:
#   1. plan onto the shared volume:  psac sweep plan --config configs/sweeps/lr.toml --out /sweep/lr
#      (or run the plan as a one-off pod mounting the same claim);
#   2. set completions to the trial count (manifest.json: len(trials)) and the image to one
#      that has `psac` on its PATH;
#   3. kubectl apply -f cluster/kubernetes/sweep-job.yaml
#   4. when it completes: psac sweep collect --out /sweep/lr
# A pod that is evicted or fails restarts its trial from the last checkpoint (backoffLimitPerIndex);
# Kubernetes sends SIGTERM on eviction and psac checkpoints before exiting (terminationGracePeriodSeconds).
apiVersion: batch/v1
kind: Job
metadata:
  name: psac-sweep-lr
spec:
  completionMode: Indexed
  completions: 16        # = number of trials
  parallelism: 4         # trials running at once
  backoffLimitPerIndex: 3
  template:
    spec:
      restartPolicy: Never
      terminationGracePeriodSeconds: 300
      containers:
        - name: trial
          image: registry.example.com/psac:latest
          command: ["sh", "-c"]
          args:
            - exec psac sweep run --out /sweep/lr --trial "$JOB_COMPLETION_INDEX" --device auto
          resources:
            requests: { cpu: "4", memory: 8Gi }
            limits: { memory: 8Gi }
            # For a GPU per trial: limits: { nvidia.com/gpu: 1 }
          volumeMounts:
            - { name: sweep, mountPath: /sweep }
      volumes:
        - name: sweep
          persistentVolumeClaim:
            claimName: psac-sweeps   # ReadWriteMany: every pod writes its own trial directory
