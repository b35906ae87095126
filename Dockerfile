# DDTV Bench image: the emulation core and the `ddtv` command line.
FROM python:3.11-slim
WORKDIR /app
COPY pyproject.toml README.md ./
COPY controller ./controller
COPY server ./server
RUN pip install --no-cache-dir .
# Until the campaign server lands, the product is the Table 2 campaign in the simulator.
CMD ["ddtv", "campaign"]
