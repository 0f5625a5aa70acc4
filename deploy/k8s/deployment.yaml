# The server: stateless (a template travels as its latent vector), so any
# replica answers any cell. Each pod loads the models once (~30 MB of ONNX)
# and holds one engine worker per core it requests.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: latentpick-server
  namespace: latentpick
  labels:
    app.kubernetes.io/name: latentpick-server
    app.kubernetes.io/part-of: latentpick
spec:
  replicas: 3
  revisionHistoryLimit: 5
  selector:
    matchLabels:
      app.kubernetes.io/name: latentpick-server
  strategy:
    type: RollingUpdate
    rollingUpdate:
      maxUnavailable: 0
      maxSurge: 1
  template:
    metadata:
      labels:
        app.kubernetes.io/name: latentpick-server
        app.kubernetes.io/part-of: latentpick
    spec:
      automountServiceAccountToken: false
      terminationGracePeriodSeconds: 30
      securityContext:
        runAsNonRoot: true
        runAsUser: 10001
        runAsGroup: 10001
        seccompProfile:
          type: RuntimeDefault
      topologySpreadConstraints:
        - maxSkew: 1
          topologyKey: kubernetes.io/hostname
          whenUnsatisfiable: ScheduleAnyway
          labelSelector:
            matchLabels:
              app.kubernetes.io/name: latentpick-server
      containers:
        - name: server
          image: registry.example.com/latentpick/server:0.1.0
          imagePullPolicy: IfNotPresent
          args: ["serve"]
          envFrom:
            - configMapRef:
                name: latentpick-server
          ports:
            - name: http
              containerPort: 8080
              protocol: TCP
            - name: grpc
              containerPort: 50051
              protocol: TCP
          # Alive as soon as it listens; ready once the models are loaded and warm.
          startupProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 2
            failureThreshold: 30
          livenessProbe:
            httpGet:
              path: /healthz
              port: http
            periodSeconds: 10
            timeoutSeconds: 3
            failureThreshold: 3
          readinessProbe:
            httpGet:
              path: /readyz
              port: http
            periodSeconds: 5
            timeoutSeconds: 3
            failureThreshold: 2
          resources:
            # Memory: 288 MiB peak in a 10-minute soak of 16 clients at 2
            # workers (src/server/README.md, "Memory under load").
            requests:
              cpu: "2"
              memory: 384Mi
            limits:
              cpu: "2"
              memory: 512Mi
          securityContext:
            allowPrivilegeEscalation: false
            readOnlyRootFilesystem: true
            capabilities:
              drop: ["ALL"]
          volumeMounts:
            - name: api-keys
              mountPath: /etc/latentpick/keys
              readOnly: true
      volumes:
        - name: api-keys
          secret:
            secretName: latentpick-api-keys
