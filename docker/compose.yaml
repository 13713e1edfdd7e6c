# sotseq service: docker compose -f docker/compose.yaml up --build
# The healthcheck comes from the image (docker/Dockerfile); trained models persist in "models".
name: sotseq
services:
  sotseq:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: sotseq:latest
    ports:
      - "8000:8000"
    environment:
      # No value: passed through from the shell; unset or empty, model upload/delete need no key.
      SOTSEQ_API_KEY:
      SOTSEQ_MAX_FRAMES: ${SOTSEQ_MAX_FRAMES:-120000}
      # 2 or more: gunicorn workers, each on its own SO_REUSEPORT socket (README, "Service").
      SOTSEQ_WORKERS: ${SOTSEQ_WORKERS:-1}
    volumes:
      - models:/data/models
    restart: unless-stopped
volumes:
  models:
