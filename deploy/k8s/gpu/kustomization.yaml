# kubectl apply -k deploy/k8s/gpu: the CPU manifests with the server moved
# to a GPU node pool (deployment.yaml here is merged over ../deployment.yaml).
apiVersion: kustomize.config.k8s.io/v1beta1
kind: Kustomization
resources:
  - ../
patches:
  - path: deployment.yaml
