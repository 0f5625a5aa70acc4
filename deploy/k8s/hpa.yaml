# Scale on CPU: the engine is CPU-bound (ZNCC and the ONNX models), so CPU
# utilisation tracks load closely. 70 % of the 2-core request leaves headroom
# for a burst of template updates while a new pod loads its models (~2 s).
apiVersion: autoscaling/v2
kind: HorizontalPodAutoscaler
metadata:
  name: latentpick-server
  namespace: latentpick
  labels:
    app.kubernetes.io/part-of: latentpick
spec:
  scaleTargetRef:
    apiVersion: apps/v1
    kind: Deployment
    name: latentpick-server
  minReplicas: 3
  maxReplicas: 20
  metrics:
    - type: Resource
      resource:
        name: cpu
        target:
          type: Utilization
          averageUtilization: 70
  behavior:
    scaleDown:
      stabilizationWindowSeconds: 300
      policies:
        - type: Pods
          value: 1
          periodSeconds: 60
