# DDTV Bench for a lab: the campaign server on PostgreSQL and one simulated bench worker.
# A real bench runs the same worker image with `--bench can --can-interface ...` on the bench
# PC. `docker compose up`, then open http://localhost:8000 (the server's log prints the
# first admin's one-time sign-in link). Set DDTV_BENCH_TOKEN (at least 16 characters) to
# your own secret; it pairs the worker with the server.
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
      DDTV_BENCHES: "sim-1=${DDTV_BENCH_TOKEN:-change-me-ddtv-bench-token}"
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
      DDTV_TOKEN: "${DDTV_BENCH_TOKEN:-change-me-ddtv-bench-token}"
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
