# The pods behind one name; the Ingress keeps each browser on one pod, ClientIP affinity does it for direct clients.
apiVersion: v1
kind: Service
metadata:
  name: unveil
  namespace: unveil
  labels:
    app.kubernetes.io/name: unveil
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: unveil
    app.kubernetes.io/component: server
  sessionAffinity: ClientIP
  sessionAffinityConfig:
    clientIP:
      timeoutSeconds: 10800
  ports:
    - name: http
      port: 80
      targetPort: http
      protocol: TCP
