# DDTV Bench services. Today: the Table 2 campaign in the simulator (what `make serve` runs).
# The campaign server (FastAPI, with PostgreSQL for a lab) and one controller worker per bench
# join this file with their issues.
services:
  campaign:
    build:
      context: .
      dockerfile: Dockerfile
    image: ddtv-bench:latest
    command: ["ddtv", "campaign"]
    restart: "no"
