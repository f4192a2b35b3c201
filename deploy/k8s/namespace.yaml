# The namespace every unveil object lives in.
apiVersion: v1
kind: Namespace
metadata:
  name: unveil
  labels:
    app.kubernetes.io/name: unveil
