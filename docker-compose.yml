# knitshell on PostgreSQL: the API, N workers (`docker compose up --scale worker=8`), a campaign
# driver and the database.
# The services install the checked-out source into a stock Python image (no Dockerfile needed).
# Workers on other hosts need nothing but KNITSHELL_DATABASE_URL pointing at the same PostgreSQL.
x-knitshell: &knitshell
  image: python:3.11-slim
  working_dir: /app
  volumes: [".:/app", "pipcache:/root/.cache/pip"]
  environment:
    KNITSHELL_DATABASE_URL: postgresql+psycopg://knitshell:knitshell@db:5432/knitshell
    PYTHONDONTWRITEBYTECODE: "1"

services:
  db:
    image: postgres:15
    environment:
      POSTGRES_USER: knitshell
      POSTGRES_PASSWORD: knitshell
      POSTGRES_DB: knitshell
    volumes: ["pgdata:/var/lib/postgresql/data"]
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U knitshell"]
      interval: 2s
      retries: 30
  migrate:
    <<: *knitshell
    command: ["sh", "-c", "pip install -q /app && knitshell db upgrade"]
    depends_on: {db: {condition: service_healthy}}
  api:
    <<: *knitshell
    command: ["sh", "-c", "pip install -q /app && knitshell serve --host 0.0.0.0 --port 8000"]
    ports: ["8000:8000"]
    depends_on: {migrate: {condition: service_completed_successfully}}
  worker:
    <<: *knitshell
    command: ["sh", "-c", "pip install -q /app && knitshell worker"]
    stop_signal: SIGTERM
    depends_on: {migrate: {condition: service_completed_successfully}}

  driver:
    <<: *knitshell
    command: ["sh", "-c", "pip install -q /app && knitshell driver"]
    stop_signal: SIGTERM
    depends_on: {migrate: {condition: service_completed_successfully}}

  # the store's ceiling (benchmarks/store.py, docs/scale-out.md): many workers with a stand-in
  # evaluation against this PostgreSQL; `docker compose --profile bench run store-bench`
  store-bench:
    <<: *knitshell
    profiles: ["bench"]
    command: ["sh", "-c", "pip install -q '/app[dev]' && python -m benchmarks.store --backends postgresql"]
    environment:
      KNITSHELL_TEST_PG: postgresql://knitshell:knitshell@db:5432/knitshell
      PYTHONDONTWRITEBYTECODE: "1"
    depends_on: {db: {condition: service_healthy}}

volumes:
  pgdata: {}
  pipcache: {}
