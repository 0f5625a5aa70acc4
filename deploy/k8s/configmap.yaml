# The server's settings (LATENTPICK_* environment; see `latentpick serve --help`).
apiVersion: v1
kind: ConfigMap
metadata:
  name: latentpick-server
  namespace: latentpick
  labels:
    app.kubernetes.io/name: latentpick-server
    app.kubernetes.io/part-of: latentpick
data:
  LATENTPICK_HTTP_ADDR: "0.0.0.0:8080"
  LATENTPICK_GRPC_ADDR: "0.0.0.0:50051"
  LATENTPICK_LOG_FORMAT: "json"
  # One engine worker per requested core; ONNX Runtime one thread each.
  LATENTPICK_WORKERS: "2"
  LATENTPICK_INTRA_THREADS: "1"
  # Requests waiting beyond the workers; more are refused with 503 + Retry-After.
  LATENTPICK_QUEUE: "16"
  LATENTPICK_MAX_BODY_BYTES: "16777216"
  LATENTPICK_API_KEYS_FILE: "/etc/latentpick/keys/api-keys"
