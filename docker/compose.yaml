# PostgreSQL + the MLflow tracking server on it + a trainer that runs the smoke sweep against the server.
#   docker compose -p ablate -f docker/compose.yaml up --build
# The UI: http://127.0.0.1:5000 (published on the loopback interface only). The project name is given with -p: the
# file keeps to the Compose specification's schema (tests/docker/compose_spec.json), which has no top-level `name`.

services:
  postgres:
    image: postgres:15.10-bookworm
    environment:
      POSTGRES_USER: ablate
      POSTGRES_PASSWORD: ablate          # change for anything but a laptop
      POSTGRES_DB: ablate
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U ablate -d ablate"]
      interval: 5s
      timeout: 5s
      retries: 20

  mlflow:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    # the same script `make server` runs; the driver is named in the URI (postgresql+psycopg2://)
    command: ["bash", "scripts/mlflow-server.sh"]
    environment:
      ABLATE_DB_URI: postgresql+psycopg2://ablate:ablate@postgres:5432/ablate
      ABLATE_ARTIFACTS: /home/ablate/artifacts
      ABLATE_SERVER_HOST: 0.0.0.0           # inside the compose network; published on 127.0.0.1 below
      ABLATE_SERVER_PORT: "5000"
    volumes:
      - artifacts:/home/ablate/artifacts
    ports:
      - "127.0.0.1:5000:5000"
    depends_on:
      postgres:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "curl", "-sf", "http://127.0.0.1:5000/health"]
      interval: 10s
      timeout: 5s
      retries: 30

  trainer:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    command: ["ablate-train", "experiment=smoke", "tracking=server"]
    environment:
      ABLATE_TRACKING_URI: http://mlflow:5000
    depends_on:
      mlflow:
        condition: service_healthy

volumes:
  pgdata:
  artifacts:
