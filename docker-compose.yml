# regrow on one host with PostgreSQL: a server and worker replicas.
#   REGROW_TOKEN=$(openssl rand -hex 16) docker compose up --scale worker=4
# Workers on other machines: regrow worker --server http://THIS_HOST:8000 --token $REGROW_TOKEN
services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: regrow
      POSTGRES_PASSWORD: ${REGROW_DB_PASSWORD:-regrow}
      POSTGRES_DB: regrow
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U regrow -d regrow"]
      interval: 5s
      timeout: 3s
      retries: 20

  server:
    build: .
    command: ["regrow", "serve"]
    environment:
      REGROW_DATABASE_URL: postgresql+psycopg://regrow:${REGROW_DB_PASSWORD:-regrow}@postgres:5432/regrow
      REGROW_DATA_DIR: /data
      REGROW_HOST: 0.0.0.0
      REGROW_PORT: "8000"
      # the server refuses a non-loopback address without a token
      REGROW_TOKEN: "${REGROW_TOKEN:?set REGROW_TOKEN}"
    volumes:
      - artifacts:/data
    ports:
      - "8000:8000"
    depends_on:
      postgres:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/v1/health', timeout=3)"]
      interval: 10s
      timeout: 5s
      retries: 6
    restart: unless-stopped

  worker:
    build: .
    command: ["regrow", "worker", "--server", "http://server:8000", "--procs", "1"]
    environment:
      REGROW_TOKEN: "${REGROW_TOKEN:?set REGROW_TOKEN}"
      REGROW_WORKER_DIR: /tmp/regrow-worker
    depends_on:
      server:
        condition: service_healthy
    deploy:
      replicas: 2
    # The first SIGTERM lets a worker finish its iteration, checkpoint and give the run back.
    stop_grace_period: 2m
    restart: unless-stopped

volumes:
  pgdata: {}
  artifacts: {}
