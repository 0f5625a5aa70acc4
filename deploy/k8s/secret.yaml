# The cells' API keys, `cell:token` per line (at least 16 characters each).
# These are placeholders: create the real Secret out of band, e.g.
#   kubectl -n latentpick create secret generic latentpick-api-keys \
#     --from-file=api-keys=./api-keys.txt --dry-run=client -o yaml | kubectl apply -f -
apiVersion: v1
kind: Secret
metadata:
  name: latentpick-api-keys
  namespace: latentpick
  labels:
    app.kubernetes.io/part-of: latentpick
type: Opaque
stringData:
  api-keys: |
    cell-a:replace-me-cell-a-0000000000
    cell-b:replace-me-cell-b-0000000000
    cell-c:replace-me-cell-c-0000000000
