# Server settings: each UNVEIL_* key is the `unveil serve` flag of the same name (docker/entrypoint.sh).
apiVersion: v1
kind: ConfigMap
metadata:
  name: unveil-settings
  namespace: unveil
  labels:
    app.kubernetes.io/name: unveil
data:
  UNVEIL_BIND: "0.0.0.0"
  UNVEIL_PORT: "8080"
  UNVEIL_BACKEND: "auto"
  # One GPU per pod (the Deployment's nvidia.com/gpu limit): "all" is that one device.
  UNVEIL_GPUS: "all"
  # Render workers sharing that GPU's volumes, each with its own CUDA stream.
  UNVEIL_WORKERS_PER_GPU: "8"
  UNVEIL_DATA_DIR: "/data"
  UNVEIL_DEMO_SIZE: "256"
  UNVEIL_MAX_SESSIONS: "32"
  # Keep in step with the Ingress's proxy-body-size and the /tmp volume's size.
  UNVEIL_MAX_UPLOAD_MB: "512"
  UNVEIL_IDLE_TIMEOUT_S: "60"
  # Behind the Ingress: the user comes from the header the authenticating proxy sets, believed only from the
  # cluster's pod network (adjust to the Ingress controller's addresses); Host must be the public name.
  UNVEIL_AUTH: "proxy"
  UNVEIL_TRUSTED_PROXY: "10.0.0.0/8"
  UNVEIL_USER_HEADER: "X-Forwarded-User"
  UNVEIL_ROLE_HEADER: "X-Forwarded-Role"
  UNVEIL_PUBLIC_HOST: "unveil.example.org"
  # The screening state: the root filesystem is read-only, so the pod's scratch volume holds it. Several pods
  # share one queue only through PostgreSQL: set UNVEIL_STORE to its conninfo (the password in a Secret's
  # PGPASSWORD, never here) and mount one shared volume for uploaded scans at the state folder.
  UNVEIL_STATE_DIR: "/tmp/unveil-state"
  UNVEIL_LOG_FORMAT: "json"
  UNVEIL_LOG_LEVEL: "info"
