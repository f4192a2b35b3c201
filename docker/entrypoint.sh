#!/bin/sh
# Container entry: `unveil serve` takes its settings from UNVEIL_* variables; any other command runs as given.
# Flags written after `serve` come last and so win over the variables (the last of a repeated option counts).
set -eu
unveil=/opt/unveil/bin/unveil
[ "${1:-}" = unveil ] && shift
if [ "${1:-}" != serve ]; then
  exec "$unveil" "$@"
fi
shift
# VARIABLE-SUFFIX:flag for every serve option; an empty or unset variable adds nothing.
for pair in BIND:--bind PORT:--port IO_THREADS:--io-threads BACKEND:--backend GPUS:--gpus \
  WORKERS_PER_GPU:--workers-per-gpu LENS_PATH_WORKERS:--lens-path-workers CPU_THREADS:--cpu-threads \
  DEMO_SIZE:--demo-size DATA_DIR:--data-dir \
  WEB_DIR:--web-dir LOG_FORMAT:--log-format LOG_LEVEL:--log-level MAX_SESSIONS:--max-sessions \
  MAX_UPLOAD_MB:--max-upload-mb WRITE_STALL_MS:--write-stall-ms SEND_BUFFER_KIB:--send-buffer-kib \
  UNSENT_LIMIT_KIB:--unsent-limit-kib IDLE_TIMEOUT_S:--idle-timeout-s \
  SCENARIO:--scenario SCENARIO_CACHE:--scenario-cache SCENARIO_GRID:--scenario-grid AUTH:--auth \
  TOKENS_FILE:--tokens-file TRUSTED_PROXY:--trusted-proxy USER_HEADER:--user-header ROLE_HEADER:--role-header \
  LOGIN_HOURS:--login-hours MAX_AUTH_FAILURES:--max-auth-failures AUTH_FAILURE_WINDOW_S:--auth-failure-window-s \
  SHUTDOWN_GRACE_S:--shutdown-grace-s PUBLIC_HOST:--public-host ALLOWED_ORIGIN:--allowed-origin CORS_ORIGIN:--cors-origin \
  TLS_CERT:--tls-cert TLS_KEY:--tls-key MAX_SESSIONS_PER_CLIENT:--max-sessions-per-client \
  MAX_REST_PER_CLIENT:--max-rest-per-client MAX_RENDER_MSAMPLES:--max-render-msamples \
  MAX_FRAME_MSAMPLES:--max-frame-msamples REST_BAND_MSAMPLES:--rest-band-msamples \
  RENDER_DEADLINE_S:--render-deadline-s FRAME_DEADLINE_S:--frame-deadline-s STUCK_WORKER_S:--stuck-worker-s \
  MAX_VOLUME_MEMORY:--max-volume-memory DECODE_TIMEOUT_S:--decode-timeout-s DECODE_CPU_S:--decode-cpu-s \
  DECODE_MARGIN_MB:--decode-margin-mb STATE_DIR:--state-dir STORE:--store INBOX:--inbox LEASE_S:--lease-s \
  MAX_RESIDENT_BAGS:--max-resident-bags PREFETCH_BAGS:--prefetch-bags TIP_RATE:--tip-rate TIP_SEED:--tip-seed \
  MATERIAL_SCALE:--material-scale REPORT_WAIT_S:--report-wait-s TOKENS_POLL_S:--tokens-poll-s \
  UPLOAD_MAX_FILES:--upload-max-files UPLOAD_MAX_EXPANDED_MB:--upload-max-expanded-mb \
  CANDIDATE_BUDGET_MS:--candidate-budget-ms CANDIDATE_THREADS:--candidate-threads CANDIDATE_WEIGHTS:--candidate-weights \
  CANDIDATE_ALARM_SCORE:--candidate-alarm-score; do
  eval "value=\${UNVEIL_${pair%%:*}:-}"
  if [ -n "$value" ]; then
    set -- "${pair#*:}" "$value" "$@"
  fi
done
exec "$unveil" serve "$@"
