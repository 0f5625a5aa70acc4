# The server on a GPU node pool: applied over the CPU Deployment by
# kustomization.yaml here (`kubectl apply -k deploy/k8s/gpu`). Needs an image
# built with `--features cuda` and the GPU ONNX Runtime library (PyPI's
# onnxruntime-gpu wheel, with CUDA 12 and cuDNN 9 in the image or on the
# node), the NVIDIA device plugin on the nodes, and nodes labelled and
# tainted for the pool as below. One GPU per pod; the engine's ZNCC and CEM
# stay on the pod's CPUs, so keep its CPU request.
apiVersion: apps/v1
kind: Deployment
metadata:
  name: latentpick-server
  namespace: latentpick
  labels:
    app.kubernetes.io/name: latentpick-server
    app.kubernetes.io/part-of: latentpick
spec:
  replicas: 2
  selector:
    matchLabels:
      app.kubernetes.io/name: latentpick-server
  template:
    metadata:
      labels:
        app.kubernetes.io/name: latentpick-server
        app.kubernetes.io/part-of: latentpick
    spec:
      nodeSelector:
        latentpick.io/pool: gpu
      tolerations:
        - key: nvidia.com/gpu
          operator: Exists
          effect: NoSchedule
      containers:
        - name: server
          image: registry.example.com/latentpick/server:0.1.0-cuda
          env:
            - name: LATENTPICK_DEVICE
              value: cuda
            # More engine workers than cores: the GPU runs the decoder
            # batches while the CPU scores the previous ones.
            - name: LATENTPICK_WORKERS
              value: "4"
          resources:
            requests:
              cpu: "4"
              memory: 2Gi
            limits:
              cpu: "4"
              memory: 4Gi
              nvidia.com/gpu: 1
