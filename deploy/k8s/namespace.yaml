apiVersion: v1
kind: Namespace
metadata:
  name: latentpick
  labels:
    app.kubernetes.io/part-of: latentpick
