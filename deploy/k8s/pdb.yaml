# Node drains and upgrades leave at least one server pod up.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: unveil
  namespace: unveil
  labels:
    app.kubernetes.io/name: unveil
spec:
  minAvailable: 1
  selector:
    matchLabels:
      app.kubernetes.io/name: unveil
      app.kubernetes.io/component: server
