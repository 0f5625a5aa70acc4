#!/usr/bin/env bash
# Installs the ONNX Runtime shared library that latentpick loads at run time.
#
#   bash deploy/install-onnxruntime.sh [DEST]      # default DEST: <repo>/.onnxruntime
#
# The library comes from PyPI's onnxruntime wheel (the only registry reachable
# from our build machines); the wheel is a zip, so no Python package is
# installed. The server finds it through ORT_DYLIB_PATH, beside its executable,
# in ../lib next to its executable, or in <repo>/.onnxruntime.
set -euo pipefail
VERSION=1.32.0
LIB="libonnxruntime.so.${VERSION}"
REPO="$(cd "$(dirname "$0")/.." && pwd)"
DEST="${1:-$REPO/.onnxruntime}"

if [ -f "$DEST/$LIB" ]; then
  echo "ONNX Runtime $VERSION already in $DEST"
  exit 0
fi
case "$(uname -m)" in
  x86_64) PLATFORM=manylinux_2_28_x86_64 ;;
  aarch64) PLATFORM=manylinux_2_28_aarch64 ;;
  *) echo "no onnxruntime wheel for $(uname -m)" >&2; exit 1 ;;
esac
TMP="$(mktemp -d)"
trap 'rm -rf "$TMP"' EXIT
python3 -m pip download --quiet --disable-pip-version-check --no-deps --only-binary=:all: \
  --platform "$PLATFORM" --python-version 3.11 --implementation cp --abi cp311 \
  "onnxruntime==${VERSION}" -d "$TMP"
WHEEL="$(ls "$TMP"/onnxruntime-"$VERSION"-*.whl)"
python3 - "$WHEEL" "$TMP" "$LIB" <<'PY'
import sys, zipfile
wheel, out, lib = sys.argv[1:]
with zipfile.ZipFile(wheel) as z:
    z.extract(f"onnxruntime/capi/{lib}", out)
PY
mkdir -p "$DEST"
mv "$TMP/onnxruntime/capi/$LIB" "$DEST/$LIB"
echo "installed ONNX Runtime $VERSION: $DEST/$LIB"
