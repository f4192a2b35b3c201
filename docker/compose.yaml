# One GPU host: the unveil server with every GPU reserved, volumes read-only from ${UNVEIL_HOST_DATA}.
#
#   UNVEIL_HOST_DATA=/srv/ct-scans docker compose -f docker/compose.yaml up -d
#
# Settings come from the environment (or an .env file beside this one); each UNVEIL_* variable is the serve flag
# of the same name (docker/entrypoint.sh), e.g. UNVEIL_MAX_SESSIONS is --max-sessions.
name: unveil

services:
  unveil:
    image: ${UNVEIL_IMAGE:-unveil:cuda}
    build:
      context: ..
      dockerfile: docker/Dockerfile
      args:
        # The tests need the real data, which is not in the build context; CI runs them.
        RUN_TESTS: "0"
    restart: unless-stopped
    ports:
      - "${UNVEIL_PUBLISH:-127.0.0.1:8080}:8080"
    volumes:
      - type: bind
        source: ${UNVEIL_HOST_DATA:-./data}
        target: /data
        read_only: true
      # Uploaded volumes are staged under /tmp; the rest of the file system stays read-only.
      - type: tmpfs
        target: /tmp
        tmpfs:
          size: 2147483648
    read_only: true
    environment:
      UNVEIL_PORT: "8080"
      UNVEIL_DATA_DIR: /data
      UNVEIL_BACKEND: ${UNVEIL_BACKEND:-auto}
      UNVEIL_GPUS: ${UNVEIL_GPUS:-all}
      UNVEIL_WORKERS_PER_GPU: ${UNVEIL_WORKERS_PER_GPU:-}
      UNVEIL_DEMO_SIZE: ${UNVEIL_DEMO_SIZE:-256}
      UNVEIL_MAX_SESSIONS: ${UNVEIL_MAX_SESSIONS:-64}
      UNVEIL_MAX_UPLOAD_MB: ${UNVEIL_MAX_UPLOAD_MB:-512}
      UNVEIL_IDLE_TIMEOUT_S: ${UNVEIL_IDLE_TIMEOUT_S:-60}
      # Published on loopback by default, so open; with UNVEIL_PUBLISH on another address set tokens:
      # UNVEIL_AUTH=tokens and UNVEIL_TOKENS_FILE (a file in the data folder, say), and UNVEIL_PUBLIC_HOST.
      UNVEIL_AUTH: ${UNVEIL_AUTH:-none}
      UNVEIL_TOKENS_FILE: ${UNVEIL_TOKENS_FILE:-}
      UNVEIL_PUBLIC_HOST: ${UNVEIL_PUBLIC_HOST:-}
      UNVEIL_TLS_CERT: ${UNVEIL_TLS_CERT:-}
      UNVEIL_TLS_KEY: ${UNVEIL_TLS_KEY:-}
      UNVEIL_LOG_FORMAT: ${UNVEIL_LOG_FORMAT:-json}
      UNVEIL_LOG_LEVEL: ${UNVEIL_LOG_LEVEL:-info}
    deploy:
      resources:
        reservations:
          devices:
            - driver: nvidia
              count: all
              capabilities: [gpu]
    healthcheck:
      test: ["CMD", "/opt/unveil/bin/unveil", "health", "--timeout-ms", "4000"]
      interval: 30s
      timeout: 5s
      start_period: 60s
      retries: 3
    stop_grace_period: 20s
    logging:
      driver: json-file
      options:
        max-size: "50m"
        max-file: "5"
