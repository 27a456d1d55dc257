# The bearer token (the server refuses a non-loopback address without one) and the
# database URL. Replace both values before applying, or create it from the command line:
#   kubectl create secret generic regrow --from-literal=token=$(openssl rand -hex 16) \
#     --from-literal=database-url=postgresql+psycopg://regrow:PASSWORD@regrow-postgres:5432/regrow \
#     --from-literal=postgres-password=PASSWORD
# With an external PostgreSQL, database-url points at it and postgres.yaml is not applied.
apiVersion: v1
kind: Secret
metadata:
  name: regrow
  labels: {app.kubernetes.io/name: regrow}
type: Opaque
stringData:
  token: CHANGE-ME
  database-url: postgresql+psycopg://regrow:CHANGE-ME@regrow-postgres:5432/regrow
  postgres-password: CHANGE-ME
