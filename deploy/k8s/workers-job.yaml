# Workers as a Job: `parallelism` pods, each `regrow worker --burst`, which pulls runs
# until the queue is empty and exits 0; the Job completes when they all have.
#
# A pod stopped before that (a node drain, a preemption, `kubectl delete pod`) gets
# SIGTERM: the worker finishes its iteration, checkpoints, gives its run back and exits
# 75 (worker/exit_codes.py). The podFailurePolicy below ignores exit 75, so such a pod is
# replaced without counting against backoffLimit, and the Job does not end while runs are
# still queued. Exit 1 (the worker itself broke) counts.
#
# terminationGracePeriodSeconds: a stop takes one iteration and a checkpoint upload. The
# longest iteration measured was 12.4 s (Maze-v1, an evaluation with video, two runs on
# 2 cores; SparseReacher's are under 1 s), the upload well under 1 s: 60 s leaves a wide
# margin before Kubernetes sends SIGKILL.
apiVersion: batch/v1
kind: Job
metadata:
  name: regrow-workers
  labels: {app.kubernetes.io/name: regrow, app.kubernetes.io/component: worker}
spec:
  parallelism: 8
  backoffLimit: 4
  podFailurePolicy:
    rules:
      - action: Ignore
        onExitCodes: {containerName: worker, operator: In, values: [75]}
      - action: Ignore
        onPodConditions:
          - {type: DisruptionTarget, status: "True"}
  template:
    metadata:
      labels: {app.kubernetes.io/name: regrow, app.kubernetes.io/component: worker}
    spec:
      restartPolicy: Never
      terminationGracePeriodSeconds: 60
      containers:
        - name: worker
          image: regrow:0.1.0
          command: ["regrow", "worker", "--server", "http://regrow-server:8000", "--burst"]
          env:
            - name: REGROW_TOKEN
              valueFrom: {secretKeyRef: {name: regrow, key: token}}
            - {name: REGROW_WORKER_DIR, value: /scratch/regrow-worker}
          resources:
            requests: {cpu: "1", memory: 2Gi}
            limits: {memory: 4Gi}
          volumeMounts:
            - {name: scratch, mountPath: /scratch}
      volumes:
        - name: scratch
          emptyDir: {}
