# DDTV Bench for a lab: the campaign server on PostgreSQL and one simulated bench worker.
# A real bench runs the same worker image with `--bench can --can-interface ...` on the bench
# PC. `docker compose up`, then open http://localhost:8000 (the server's log prints the
# first admin's one-time sign-in link). DDTV_BENCH_TOKEN must be set, to a secret of your own
# of at least 32 characters (say `python3 -c "import secrets; print(secrets.token_urlsafe(32))"`,
# in a .env file beside this one); it pairs the worker with the server. Behind TLS, see
# docs/operations.md ("Lab deployment").
services:
  db:
    image: postgres:15
    environment:
      POSTGRES_USER: ddtv
      POSTGRES_PASSWORD: ddtv
      POSTGRES_DB: ddtv
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U ddtv -d ddtv"]
      interval: 2s
      timeout: 3s
      retries: 30
    restart: unless-stopped

  server:
    build:
      context: .
      dockerfile: Dockerfile
    image: ddtv-bench:latest
    command: ["ddtv", "serve", "--host", "0.0.0.0", "--port", "8000", "--data-dir", "/data",
              "--public-url", "http://localhost:8000"]
    environment:
      DDTV_DATABASE_URL: postgresql://ddtv:ddtv@db:5432/ddtv
      DDTV_BENCHES: "sim-1=${DDTV_BENCH_TOKEN:?set DDTV_BENCH_TOKEN to a secret of at least 32 characters}"
    ports:
      - "127.0.0.1:8000:8000"
    volumes:
      - serverdata:/data
    depends_on:
      db:
        condition: service_healthy
    restart: unless-stopped

  bench-sim:
    image: ddtv-bench:latest
    build:
      context: .
      dockerfile: Dockerfile
    command: ["ddtv", "controller", "--server", "ws://server:8000/ws/bench", "--bench", "sim",
              "--name", "sim-1", "--runs-dir", "/runs"]
    environment:
      DDTV_TOKEN: "${DDTV_BENCH_TOKEN:?set DDTV_BENCH_TOKEN to a secret of at least 32 characters}"
    volumes:
      - benchruns:/runs
    depends_on:
      - server
    stop_grace_period: 30s
    restart: unless-stopped

volumes:
  pgdata:
  serverdata:
  benchruns:
