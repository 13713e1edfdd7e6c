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
      # No value: passed through from the shell, or left unset so model upload/delete need no
      # key. (An empty SOTSEQ_API_KEY counts as a key, the empty string, and locks them.)
      SOTSEQ_API_KEY:
      SOTSEQ_MAX_FRAMES: ${SOTSEQ_MAX_FRAMES:-120000}
    volumes:
      - models:/data/models
    restart: unless-stopped
volumes:
  models:
