# The server pods: one GPU each, settings from the ConfigMap, scans read-only at /data, probes on the health route.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: unveil
  namespace: unveil
  labels:
    app.kubernetes.io/name: unveil
    app.kubernetes.io/component: server
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: unveil
      app.kubernetes.io/component: server
  strategy:
    type: RollingUpdate
    rollingUpdate:
      # A surge pod would wait for a free GPU; replace one pod at a time instead (the PDB keeps the rest up).
      maxSurge: 0
      maxUnavailable: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: unveil
        app.kubernetes.io/component: server
      annotations:
        prometheus.io/scrape: "true"
        prometheus.io/port: "8080"
        prometheus.io/path: /api/v1/metrics
    spec:
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        fsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      # Open sessions get SIGTERM and this long to end; clients reconnect to another pod.
      terminationGracePeriodSeconds: 30
      tolerations:
        - key: nvidia.com/gpu
          operator: Exists
          effect: NoSchedule
      containers:
        - name: unveil
          image: unveil:cuda
          imagePullPolicy: IfNotPresent
          args: ["unveil", "serve"]
          envFrom:
            - configMapRef:
                name: unveil-settings
          env:
            # The root file system is read-only; the CUDA JIT cache goes to the scratch volume.
            - name: CUDA_CACHE_PATH
              value: /tmp/cuda-cache
          ports:
            - name: http
              containerPort: 8080
              protocol: TCP
          # Loading every volume of /data onto the GPU happens before the port opens: up to 5 minutes.
          startupProbe:
            httpGet:
              path: /api/v1/health
              port: http
            periodSeconds: 5
            failureThreshold: 60
          readinessProbe:
            httpGet:
              path: /api/v1/health
              port: http
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          livenessProbe:
            httpGet:
              path: /api/v1/health
              port: http
            periodSeconds: 20
            timeoutSeconds: 5
            failureThreshold: 3
          resources:
            requests:
              cpu: "4"
              memory: 16Gi
              nvidia.com/gpu: 1
            limits:
              cpu: "8"
              memory: 32Gi
              nvidia.com/gpu: 1
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: data
              mountPath: /data
              readOnly: true
            - name: scratch
              mountPath: /tmp
      volumes:
        - name: data
          persistentVolumeClaim:
            claimName: unveil-data
            readOnly: true
        # Uploaded volumes are staged here before loading (--max-upload-mb each).
        - name: scratch
          emptyDir:
            sizeLimit: 2Gi
