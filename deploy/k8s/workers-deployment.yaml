# Workers as a Deployment: `replicas` long-lived workers that wait for new experiments
# (no --burst), for a server that is always busy. Scale with
#   kubectl scale deployment regrow-workers --replicas=16
# A pod being removed gets SIGTERM and gives its run back within one iteration (see
# workers-job.yaml for the grace period); the Deployment starts a new one, whatever its
# exit code.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: regrow-workers
  labels: {app.kubernetes.io/name: regrow, app.kubernetes.io/component: worker}
spec:
  replicas: 4
  selector:
    matchLabels: {app.kubernetes.io/name: regrow, app.kubernetes.io/component: worker}
  template:
    metadata:
      labels: {app.kubernetes.io/name: regrow, app.kubernetes.io/component: worker}
    spec:
      terminationGracePeriodSeconds: 60
      containers:
        - name: worker
          image: regrow:0.1.0
          command: ["regrow", "worker", "--server", "http://regrow-server:8000"]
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
