#!/usr/bin/env bash
# Builds the server and cell images with buildah, runs them, and checks them
# from outside; validates the compose file and the Kubernetes manifests.
#
#   sudo bash deploy/check-image.sh            # everything (~15 min on 2 cores, the first time)
#   bash deploy/check-image.sh --manifests     # only the compose and Kubernetes validation (no root)
#
# Needs buildah and debootstrap (apt-get install buildah debootstrap) and
# python3. With no registry to pull from, the base images are local
# stand-ins made by deploy/base-images.sh; elsewhere set RUST_IMAGE and
# DEBIAN_IMAGE to the public ones (or leave the Dockerfile's defaults with
# `docker build`). Prints the image sizes and fails if the server image is
# above 250 MB, if /readyz never answers, if /v1/refine does not return
# detections for a real frame, or if three cell images, each with its own
# compose configuration and key, cannot pick against the server image at once.
set -euo pipefail
REPO="$(cd "$(dirname "$0")/.." && pwd)"
cd "$REPO"
section() { printf '\n== %s\n' "$*"; }

validate_manifests() {
  section "compose file and Kubernetes manifests"
  local venv="$REPO/.tools/validate"
  if [ ! -x "$venv/bin/check-jsonschema" ]; then
    python3 -m venv "$venv"
    "$venv/bin/pip" install --quiet --disable-pip-version-check -r deploy/validate-requirements.txt
  fi
  # The compose specification's JSON schema (vendored by check-jsonschema).
  "$venv/bin/check-jsonschema" --builtin-schema vendor.compose-spec deploy/compose.yaml
  # What the schema cannot see: every referenced config, secret and volume
  # is declared and its file exists; each cell has its own key, listed in
  # the server's key file, under the path its configuration reads.
  "$venv/bin/python" deploy/check_compose.py deploy/compose.yaml
  # Every manifest against the Kubernetes 1.33 schemas, unknown fields refused.
  local manifests=()
  for f in deploy/k8s/*.yaml deploy/k8s/gpu/*.yaml; do
    case "$f" in */kustomization.yaml) ;; *) manifests+=("$f") ;; esac
  done
  "$venv/bin/kubernetes-validate" --kubernetes-version 1.33.0 --strict "${manifests[@]}"
  "$venv/bin/python" deploy/check_kustomize.py deploy/k8s/kustomization.yaml deploy/k8s/gpu/kustomization.yaml
}

if [ "${1:-}" = "--manifests" ]; then
  validate_manifests
  exit 0
fi

[ "$(id -u)" = 0 ] || { echo "building images with buildah needs root here (or run with --manifests)" >&2; exit 1; }
export BUILDAH_ISOLATION=chroot
RUST_IMAGE="${RUST_IMAGE:-localhost/latentpick-base/rust:bookworm}"
DEBIAN_IMAGE="${DEBIAN_IMAGE:-localhost/latentpick-base/debian:bookworm-slim}"
SERVER_IMAGE=localhost/latentpick:server
CELL_IMAGE=localhost/latentpick:cell
CELL_SIM_IMAGE=localhost/latentpick:cell-sim
PORT="${CHECK_PORT:-18080}"
GRPC_PORT="${CHECK_GRPC_PORT:-15051}"

if [[ "$RUST_IMAGE" == localhost/latentpick-base/* ]]; then
  section "local base images"
  bash deploy/base-images.sh
fi

build() {
  local target=$1 tag=$2
  section "build $tag (target $target)"
  local started=$SECONDS
  buildah build --isolation chroot --format docker --layers -f deploy/Dockerfile --target "$target" \
    --build-arg RUST_IMAGE="$RUST_IMAGE" --build-arg DEBIAN_IMAGE="$DEBIAN_IMAGE" -t "$tag" . >/tmp/latentpick-build-"$target".log 2>&1 ||
    { tail -40 /tmp/latentpick-build-"$target".log; echo "build of $target failed" >&2; exit 1; }
  echo "built $tag in $((SECONDS - started)) s (log: /tmp/latentpick-build-$target.log)"
}
build server "$SERVER_IMAGE"
build cell "$CELL_IMAGE"
build cell-sim "$CELL_SIM_IMAGE"

section "image sizes"
image_mb() {
  # Uncompressed size of the image's layers, as `docker images` shows it.
  buildah images --format '{{.Name}}:{{.Tag}} {{.Size}}' | awk -v n="$1" '$1 == n { print $2, $3 }'
}
for image in "$DEBIAN_IMAGE" "$SERVER_IMAGE" "$CELL_IMAGE" "$CELL_SIM_IMAGE"; do
  printf '%-48s %s\n' "$image" "$(image_mb "$image")"
done
server_mb=$(buildah images --format '{{.Name}}:{{.Tag}} {{.Size}}' | awk -v n="$SERVER_IMAGE" '
  $1 == n { v = $2; u = $3; if (u == "GB") v *= 1000; else if (u == "kB") v /= 1000; printf "%d", v }')
echo "server image: ${server_mb} MB (goal <= 250 MB)"
[ "${server_mb:-999}" -le 250 ] || { echo "the server image is over 250 MB" >&2; exit 1; }

section "what the server image holds"
ctr=$(buildah from "$SERVER_IMAGE")
cell_ctrs=()
server_pid=""
cleanup() {
  [ -n "$server_pid" ] && kill "$server_pid" 2>/dev/null && wait "$server_pid" 2>/dev/null || true
  buildah rm "$ctr" "${cell_ctrs[@]}" >/dev/null 2>&1 || true
}
trap cleanup EXIT
buildah inspect --type image --format 'user {{.Docker.Config.User}}; healthcheck {{.Docker.Config.Healthcheck.Test}}; entrypoint {{.Docker.Config.Entrypoint}} {{.Docker.Config.Cmd}}{{println}}' "$SERVER_IMAGE"
buildah run --isolation chroot "$ctr" -- sh -c 'id; ls -la /opt/latentpick/bin /opt/latentpick/lib /opt/latentpick/models; command -v cargo rustc python3 curl || echo "no cargo, rustc, python3 or curl"'
if buildah run --isolation chroot "$ctr" -- sh -c 'command -v cargo || command -v python3' >/dev/null 2>&1; then
  echo "the runtime image holds a toolchain or Python" >&2
  exit 1
fi

section "run the server image (chroot isolation, host network) and ask it from outside"
# As deploy/compose.yaml runs it: the cells' keys mounted as a secret file.
buildah run --isolation chroot \
  --volume "$REPO/deploy/compose/api-keys.txt:/run/secrets/api-keys:ro" \
  --env LATENTPICK_API_KEYS_FILE=/run/secrets/api-keys \
  --env LATENTPICK_HTTP_ADDR=127.0.0.1:$PORT --env LATENTPICK_GRPC_ADDR=127.0.0.1:$GRPC_PORT \
  --env LATENTPICK_WORKERS=2 \
  "$ctr" -- /opt/latentpick/bin/latentpick-server serve >/tmp/latentpick-image-server.log 2>&1 &
server_pid=$!
ready=""
for _ in $(seq 1 120); do
  if curl -fsS "http://127.0.0.1:$PORT/readyz" >/dev/null 2>&1; then ready=1; break; fi
  kill -0 "$server_pid" 2>/dev/null || break
  sleep 0.5
done
[ -n "$ready" ] || { tail -20 /tmp/latentpick-image-server.log; echo "/readyz never answered 200" >&2; exit 1; }
echo "/healthz: $(curl -fsS "http://127.0.0.1:$PORT/healthz")   /readyz: $(curl -fsS "http://127.0.0.1:$PORT/readyz")"
buildah run --isolation chroot "$ctr" -- /opt/latentpick/bin/latentpick-server healthcheck --addr "127.0.0.1:$PORT"

frame=models/reference/detector_frame_0.png
code=$(curl -s -o /dev/null -w '%{http_code}' -X POST -H 'Content-Type: image/png' --data-binary @"$frame" \
  "http://127.0.0.1:$PORT/v1/refine")
echo "without a key: $code"
[ "$code" = 401 ] || { echo "expected 401 without a bearer token" >&2; exit 1; }
reply=$(curl -fsS -X POST -H 'Content-Type: image/png' -H "Authorization: Bearer $(cat deploy/compose/cell-a.key)" \
  --data-binary @"$frame" "http://127.0.0.1:$PORT/v1/refine?strategy=cem_warm")
python3 - "$reply" <<'PY'
import json, sys
r = json.loads(sys.argv[1])
dets = r["detections"]
assert dets, f"no detections: {r}"
best = max(dets, key=lambda d: d["score"])
accepted = sum(1 for d in dets if d["accepted"])
print(f"/v1/refine: {len(dets)} proposals, {accepted} accepted; best score {best['score']:.3f} "
      f"at {[round(v) for v in best['box']]}, latent {[round(v, 3) for v in best['latent']]}; "
      f"compute {r['timings']['compute_ms']:.0f} ms")
PY

section "the hardware cell image has no simulator"
ctr_hw=$(buildah from "$CELL_IMAGE")
cell_ctrs+=("$ctr_hw")
if buildah run --isolation chroot "$ctr_hw" -- /usr/local/bin/latentpick-cell sim-arm --help >/dev/null 2>&1; then
  echo "the hardware cell image's latentpick-cell has the simulated arm" >&2
  exit 1
fi
refusal=$(buildah run --isolation chroot "$ctr_hw" -- /usr/local/bin/latentpick-cell run --camera sim --robot-port sim \
  --status-addr off 2>&1 || true)
grep -q "built without the simulator" <<<"$refusal" ||
  { echo "$refusal"; echo "the hardware cell did not refuse camera.source = sim clearly" >&2; exit 1; }
echo "latentpick-cell in $CELL_IMAGE: no sim-arm; camera.source = sim refused: $(tail -1 <<<"$refusal")"

section "three simulated cell images pick against the server image at once (the compose cells' configs and keys)"
cell_pids=()
for c in a b c; do
  ctr_c=$(buildah from "$CELL_SIM_IMAGE")
  cell_ctrs+=("$ctr_c")
  # compose.yaml's mounts; the server is on this host rather than at http://server:8080.
  buildah run --isolation chroot \
    --volume "$REPO/deploy/compose/cell-$c.toml:/etc/latentpick/cell.toml:ro" \
    --volume "$REPO/deploy/compose/cell-$c.key:/run/secrets/cell-$c-key:ro" \
    "$ctr_c" -- /usr/local/bin/latentpick-cell run --server "http://127.0.0.1:$PORT" --status-addr off \
    --trials 2 --pause-s 0 --max-attempts 3 >/tmp/latentpick-image-cell-$c.jsonl 2>/tmp/latentpick-image-cell-$c.log &
  cell_pids+=($!)
done
for i in "${!cell_pids[@]}"; do
  wait "${cell_pids[$i]}" || { tail -5 /tmp/latentpick-image-cell-*.log; echo "cell ${i} failed" >&2; exit 1; }
done
python3 - /tmp/latentpick-image-cell-{a,b,c}.jsonl <<'PY'
import json, sys
for path in sys.argv[1:]:
    reports = [json.loads(line) for line in open(path) if line.strip()]
    assert len(reports) == 2 and all(r["attempts"] == 3 for r in reports), reports
    print(f"{path}: " + "; ".join(
        f"{r['trial']}: {r['attempts']} attempts, {r['successes']} picked, {r['frames']} frames" for r in reports))
PY
# The server counted each cell's requests under its own key's name.
metrics=$(curl -fsS "http://127.0.0.1:$PORT/metrics")
grep 'latentpick_requests_total.*cell="cell-' <<<"$metrics"
for c in a b c; do
  grep -q "status=\"200\",cell=\"cell-$c\"" <<<"$metrics" ||
    { echo "the server's metrics show no answered request of cell-$c" >&2; exit 1; }
done

validate_manifests
section "image check passed"
