"""Simulator data sets for training: runs `latentpick sim export` and reads its output.

Every data set is produced by the Rust simulator from presets and seeds, so a
model can be reproduced from the command, preset list and seed recorded in
`models/manifest.json`.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
MODELS = REPO / "models"
BUILD = MODELS / "build"

# Presets without distractors: the detector and the VAE never see coins or washers.
NUT_ONLY_PRESETS = ("poses", "overlap", "lighting")


def latentpick_binary() -> Path:
    """Builds (if needed) and returns the release `latentpick` binary."""
    explicit = os.environ.get("LATENTPICK_BIN")
    if explicit:
        return Path(explicit)
    subprocess.run(
        ["cargo", "build", "--release", "--quiet", "-p", "latentpick"], cwd=REPO, check=True
    )
    return REPO / "target" / "release" / "latentpick"


def export(out: Path, presets: tuple[str, ...], seed: int, count: int) -> Path:
    """Exports `count` scenes per preset, seeds `seed..seed+count`, into `out`.

    A folder that already holds an export of the same request is reused.
    """
    request = {"presets": list(presets), "seed": seed, "count": count}
    stamp = out / "request.json"
    if stamp.exists() and json.loads(stamp.read_text()) == request:
        return out
    out.mkdir(parents=True, exist_ok=True)
    for sub in ("images", "labels", "crops", "scenes"):
        for old in (out / sub).glob("*"):
            old.unlink()
    cmd = [
        str(latentpick_binary()), "sim", "export",
        "--presets", ",".join(presets),
        "--seed", str(seed), "--count", str(count), "--out", str(out),
    ]
    print("+", " ".join(cmd), file=sys.stderr)
    subprocess.run(cmd, check=True, stderr=subprocess.DEVNULL)
    stamp.write_text(json.dumps(request))
    return out


def sha256(path: Path) -> str:
    """The hex SHA-256 of a file."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def update_manifest(role: str, entry: dict) -> None:
    """Replaces the manifest's entry for `role` (other roles are kept)."""
    path = MODELS / "manifest.json"
    manifest = json.loads(path.read_text()) if path.exists() else {"format": 1, "models": []}
    manifest["models"] = [m for m in manifest["models"] if m["role"] != role] + [dict(role=role, **entry)]
    order = ["detector", "decoder", "encoder", "template_library"]
    manifest["models"].sort(key=lambda m: order.index(m["role"]) if m["role"] in order else len(order))
    path.write_text(json.dumps(manifest, indent=2) + "\n")
