# Keep two servers up through node drains and upgrades.
apiVersion: policy/v1
kind: PodDisruptionBudget
metadata:
  name: latentpick-server
  namespace: latentpick
  labels:
    app.kubernetes.io/part-of: latentpick
spec:
  minAvailable: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: latentpick-server
