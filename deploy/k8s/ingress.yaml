# HTTPS and basic authentication in front of the pods (ingress-nginx), with cookie affinity so that a browser's
# WebSocket session, its uploads and its REST calls reach the same pod. Needs the secrets unveil-tls and
# unveil-basic-auth (README, Deployment).
apiVersion: networking.k8s.io/v1
kind: Ingress
metadata:
  name: unveil
  namespace: unveil
  labels:
    app.kubernetes.io/name: unveil
  annotations:
    nginx.ingress.kubernetes.io/affinity: "cookie"
    nginx.ingress.kubernetes.io/affinity-mode: "persistent"
    nginx.ingress.kubernetes.io/session-cookie-name: "unveil-pod"
    nginx.ingress.kubernetes.io/session-cookie-max-age: "28800"
    nginx.ingress.kubernetes.io/session-cookie-secure: "true"
    nginx.ingress.kubernetes.io/session-cookie-samesite: "Strict"
    # A lens session is one long-lived WebSocket: an hour without traffic either way before nginx closes it
    # (the server's own idle timeout, pings included, is shorter).
    nginx.ingress.kubernetes.io/proxy-read-timeout: "3600"
    nginx.ingress.kubernetes.io/proxy-send-timeout: "3600"
    # Volume uploads up to the server's --max-upload-mb.
    nginx.ingress.kubernetes.io/proxy-body-size: "512m"
    nginx.ingress.kubernetes.io/ssl-redirect: "true"
    nginx.ingress.kubernetes.io/auth-type: "basic"
    nginx.ingress.kubernetes.io/auth-secret: "unveil-basic-auth"
    nginx.ingress.kubernetes.io/auth-realm: "unveil"
spec:
  ingressClassName: nginx
  tls:
    - hosts:
        - unveil.example.org
      secretName: unveil-tls
  rules:
    - host: unveil.example.org
      http:
        paths:
          - path: /
            pathType: Prefix
            backend:
              service:
                name: unveil
                port:
                  name: http
