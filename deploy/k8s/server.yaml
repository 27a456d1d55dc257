# The regrow server: the API, the page and the queue. Workers reach it at
# http://regrow-server:8000.
# Replicas: ONE pod, of REGROW_SERVER_WORKERS server processes (4 here; one per core the pod
# gets: docs/server.md, "Replicas"). The processes share the database and the artifacts'
# directory. The artifacts (MCAP logs, checkpoints, videos) sit on a ReadWriteOnce volume,
# which one node mounts, so the pod count stays 1 and updates recreate it. More pods need the
# data directory on a ReadWriteMany volume (NFS, CephFS): with it set replicas > 1 and drop
# the Recreate strategy; nothing else a request needs lives in a pod's memory.
# The image: `docker build -t REGISTRY/regrow:0.1.0 .` from the repository, pushed where
# the cluster can pull it; set it here and in workers-*.yaml.
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: regrow-artifacts
  labels: {app.kubernetes.io/name: regrow, app.kubernetes.io/component: server}
spec:
  accessModes: [ReadWriteOnce]
  resources:
    requests: {storage: 20Gi}
---
apiVersion: v1
kind: Service
metadata:
  name: regrow-server
  labels: {app.kubernetes.io/name: regrow, app.kubernetes.io/component: server}
spec:
  selector: {app.kubernetes.io/name: regrow, app.kubernetes.io/component: server}
  ports:
    - {name: http, port: 8000, targetPort: 8000}
---
apiVersion: apps/v1
kind: Deployment
metadata:
  name: regrow-server
  labels: {app.kubernetes.io/name: regrow, app.kubernetes.io/component: server}
spec:
  replicas: 1
  strategy: {type: Recreate}
  selector:
    matchLabels: {app.kubernetes.io/name: regrow, app.kubernetes.io/component: server}
  template:
    metadata:
      labels: {app.kubernetes.io/name: regrow, app.kubernetes.io/component: server}
    spec:
      securityContext: {fsGroup: 1000}
      containers:
        - name: server
          image: regrow:0.1.0
          command: ["regrow", "serve"]
          env:
            - {name: REGROW_HOST, value: 0.0.0.0}
            - {name: REGROW_PORT, value: "8000"}
            - {name: REGROW_DATA_DIR, value: /data}
            - {name: REGROW_SERVER_WORKERS, value: "4"}
            - name: REGROW_DATABASE_URL
              valueFrom: {secretKeyRef: {name: regrow, key: database-url}}
            - name: REGROW_TOKEN
              valueFrom: {secretKeyRef: {name: regrow, key: token}}
          ports:
            - {name: http, containerPort: 8000}
          readinessProbe:
            httpGet: {path: /api/v1/health, port: http}
            periodSeconds: 10
          livenessProbe:
            httpGet: {path: /api/v1/health, port: http}
            periodSeconds: 30
            failureThreshold: 6
          volumeMounts:
            - {name: artifacts, mountPath: /data}
      volumes:
        - name: artifacts
          persistentVolumeClaim: {claimName: regrow-artifacts}
