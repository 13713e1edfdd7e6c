# sotseq REST/WebSocket service. Build from the repository root:
#   docker build -f docker/Dockerfile -t sotseq .
# One pinned base for both stages: the venv's python links into /usr/local of this image.
FROM python:3.11.11-slim-bookworm AS base

# Builder: the same scripts/install.sh that CI runs, into /opt/venv.
FROM base AS builder
ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1
WORKDIR /src
COPY pyproject.toml README.md ./
COPY sotseq/ sotseq/
COPY service/ service/
COPY scripts/install.sh scripts/install.sh
RUN scripts/install.sh /opt/venv

# Runtime: the venv only, run as an unprivileged user; trained models live in a volume.
FROM base
ENV PATH=/opt/venv/bin:$PATH \
    PYTHONDONTWRITEBYTECODE=1 \
    PYTHONUNBUFFERED=1 \
    SOTSEQ_MODEL_DIR=/data/models
RUN groupadd --system --gid 10001 sotseq \
    && useradd --system --uid 10001 --gid sotseq --create-home --home-dir /home/sotseq \
        --shell /usr/sbin/nologin sotseq \
    && mkdir -p /data/models \
    && chown -R sotseq:sotseq /data
COPY --from=builder /opt/venv /opt/venv
USER 10001:10001
WORKDIR /home/sotseq
VOLUME ["/data/models"]
EXPOSE 8000
# No curl in the slim image: the venv's python asks /health (urlopen raises on refusal or non-2xx).
HEALTHCHECK --interval=30s --timeout=5s --start-period=30s --retries=3 \
    CMD ["python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/health', timeout=4)"]
CMD ["sotseq", "serve", "--host", "0.0.0.0", "--port", "8000"]
