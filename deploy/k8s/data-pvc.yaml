# The scans every pod serves, read-only: one claim mounted by all replicas (a ReadOnlyMany-capable class).
apiVersion: v1
kind: PersistentVolumeClaim
metadata:
  name: unveil-data
  namespace: unveil
  labels:
    app.kubernetes.io/name: unveil
spec:
  accessModes:
    - ReadOnlyMany
  resources:
    requests:
      storage: 200Gi
