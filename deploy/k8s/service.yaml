# Cells reach the server at http://latentpick-server.latentpick:8080 (or
# gRPC on 50051); from outside the cluster, put an Ingress or a LoadBalancer
# in front of this Service.
apiVersion: v1
kind: Service
metadata:
  name: latentpick-server
  namespace: latentpick
  labels:
    app.kubernetes.io/name: latentpick-server
    app.kubernetes.io/part-of: latentpick
spec:
  type: ClusterIP
  selector:
    app.kubernetes.io/name: latentpick-server
  ports:
    - name: http
      port: 8080
      targetPort: http
      protocol: TCP
    - name: grpc
      port: 50051
      targetPort: grpc
      protocol: TCP
      appProtocol: grpc
