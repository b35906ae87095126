# DDTV Bench image: the campaign server (`ddtv serve`) and the controller worker
# (`ddtv controller`). Installed editable so that migrations/ and frontend/ are found beside
# the package, as in a source checkout.
FROM python:3.11-slim
# pg_dump and pg_restore, for `ddtv backup` of a PostgreSQL database
RUN apt-get update \
    && apt-get install -y --no-install-recommends postgresql-client \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY pyproject.toml README.md alembic.ini ./
COPY controller ./controller
COPY server ./server
COPY migrations ./migrations
COPY frontend ./frontend
RUN pip install --no-cache-dir -e .
EXPOSE 8000
CMD ["ddtv", "serve", "--host", "0.0.0.0", "--port", "8000", "--data-dir", "/data"]
