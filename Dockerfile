# cellseq planning service. Build: docker build -t cellseq .   Run: docker compose up
FROM python:3.11-slim AS base
ENV PYTHONDONTWRITEBYTECODE=1 PYTHONUNBUFFERED=1 PIP_NO_CACHE_DIR=1
# libgl/libglib for trimesh's optional imports; libgomp for pinocchio and torch; g++ for the
# compiled state checker (setup.py)
RUN apt-get update \
    && apt-get install -y --no-install-recommends libgomp1 libglib2.0-0 g++ \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /app
COPY pyproject.toml setup.py README.md ./
COPY robots robots
COPY sequencing sequencing
COPY service service
# The gRPC stubs are committed (service/grpc/gen), so the image needs no protoc.
# The service runs unprivileged; it writes only its store (/data), its mesh cache and
# temporary files. /srv/cellseq is the folder of files requests may name by path (cells/,
# parts/, models/; docs/api.md "Files on the server"), mounted read-only by compose.yaml and
# left root's: empty unless mounted.
RUN pip install --extra-index-url https://download.pytorch.org/whl/cpu . \
    && useradd --create-home --uid 10001 cellseq \
    && mkdir /data && chown cellseq /data \
    && mkdir -p /srv/cellseq
USER cellseq
ENV CELLSEQ_DB=/data/cellseq.db
EXPOSE 50051
HEALTHCHECK --interval=10s --timeout=5s --start-period=60s --retries=3 \
    CMD ["python", "-m", "service.grpc.healthcheck", "127.0.0.1:50051"]
# SIGTERM: health goes NOT_SERVING, in-flight requests get --grace seconds to finish.
STOPSIGNAL SIGTERM
CMD ["cellseq", "serve", "--host", "0.0.0.0", "--port", "50051", "--workers", "2", "--data-dir", "/srv/cellseq"]
