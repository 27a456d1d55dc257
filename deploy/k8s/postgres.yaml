# PostgreSQL for the server, one replica with its own volume. Skip this file to use an
# external database (a managed one): put its URL in the secret's database-url.
apiVersion: v1
kind: Service
metadata:
  name: regrow-postgres
  labels: {app.kubernetes.io/name: regrow, app.kubernetes.io/component: database}
spec:
  selector: {app.kubernetes.io/name: regrow, app.kubernetes.io/component: database}
  ports:
    - {name: postgres, port: 5432, targetPort: 5432}
---
apiVersion: apps/v1
kind: StatefulSet
metadata:
  name: regrow-postgres
  labels: {app.kubernetes.io/name: regrow, app.kubernetes.io/component: database}
spec:
  serviceName: regrow-postgres
  replicas: 1
  selector:
    matchLabels: {app.kubernetes.io/name: regrow, app.kubernetes.io/component: database}
  template:
    metadata:
      labels: {app.kubernetes.io/name: regrow, app.kubernetes.io/component: database}
    spec:
      containers:
        - name: postgres
          image: postgres:15
          env:
            - {name: POSTGRES_USER, value: regrow}
            - {name: POSTGRES_DB, value: regrow}
            - name: POSTGRES_PASSWORD
              valueFrom: {secretKeyRef: {name: regrow, key: postgres-password}}
            - {name: PGDATA, value: /var/lib/postgresql/data/pgdata}
          ports:
            - {name: postgres, containerPort: 5432}
          readinessProbe:
            exec: {command: ["pg_isready", "-U", "regrow", "-d", "regrow"]}
            periodSeconds: 5
          volumeMounts:
            - {name: data, mountPath: /var/lib/postgresql/data}
  volumeClaimTemplates:
    - metadata:
        name: data
      spec:
        accessModes: [ReadWriteOnce]
        resources:
          requests: {storage: 10Gi}
