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
# Crowded bins (nuts poured in tight groups, touching and mostly flat), drawn
# in the randomized style only: `--clustered-scenes`.
CLUSTERED_PRESETS = ("clustered",)
# Stacked bins (flat nuts two and three high on others), drawn in the
# randomized style only: `--stacked-scenes`.
STACKED_PRESETS = ("stacked",)

# Seeds of the data sets. The paper style trains on 0.., is held out at
# HELD_OUT_SEED..; the randomized style trains on RANDOMIZED_SEED.. and is
# validated on RANDOMIZED_VAL_SEED... The evaluation uses 200 000.. and
# tuning 300 000.., so none of these meet it; the held_out style is never
# exported for training.
HELD_OUT_SEED = 100_000
RANDOMIZED_SEED = 1_000_000
RANDOMIZED_VAL_SEED = 1_100_000


def latentpick_binary() -> Path:
    """Builds (if needed) and returns the release `latentpick` binary."""
    explicit = os.environ.get("LATENTPICK_BIN")
    if explicit:
        return Path(explicit)
    subprocess.run(
        ["cargo", "build", "--release", "--quiet", "-p", "latentpick"], cwd=REPO, check=True
    )
    return REPO / "target" / "release" / "latentpick"


def simulator_digest() -> str:
    """SHA-256 over the simulator's sources: an export made by other code is not reused."""
    digest = hashlib.sha256()
    for path in sorted((REPO / "src" / "sim" / "src").rglob("*.rs")):
        digest.update(path.relative_to(REPO).as_posix().encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()


def export(out: Path, presets: tuple[str, ...], seed: int, count: int, style: str = "paper") -> Path:
    """Exports `count` scenes per preset in `style`, seeds `seed..seed+count`, into `out`.

    A folder that already holds an export of the same request is reused.
    """
    if style in ("held_out", "held_out_5"):
        raise SystemExit(f"the {style} style is for evaluation only; never train on it")
    request = {"presets": list(presets), "seed": seed, "count": count, "simulator": simulator_digest()}
    if style != "paper":
        request["style"] = style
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
        "--seed", str(seed), "--count", str(count), "--out", str(out), "--style", style,
    ]
    print("+", " ".join(cmd), file=sys.stderr)
    subprocess.run(cmd, check=True, stderr=subprocess.DEVNULL)
    stamp.write_text(json.dumps(request))
    return out


def randomized_sets(randomized: int, clustered: int, stacked: int = 0) -> list[tuple[str, tuple[str, ...], int]]:
    """The randomized style's training sets in use, in order: (name, presets, scenes per preset)."""
    sets = (("randomized", NUT_ONLY_PRESETS, randomized), ("clustered", CLUSTERED_PRESETS, clustered),
            ("stacked", STACKED_PRESETS, stacked))
    return [s for s in sets if s[2] > 0]


def training_data(work: Path, seed: int, paper: int, randomized: int, held_out: int,
                  clustered: int = 0, stacked: int = 0) -> tuple[list[Path], list[Path]]:
    """The training and validation exports: `paper` scenes per preset of the
    paper style, `randomized` of the randomized style, and `clustered` and
    `stacked` randomized-style scenes of those presets (seeds offset by
    `seed`), and `held_out` validation scenes per preset of each set in
    use (none when `held_out` is 0). Returns (training folders, validation folders)."""
    train = [export(work / "train", NUT_ONLY_PRESETS, seed, paper)] if paper > 0 else []
    val = [export(work / "val", NUT_ONLY_PRESETS, HELD_OUT_SEED + seed, held_out)] if paper > 0 and held_out > 0 else []
    for name, presets, count in randomized_sets(randomized, clustered, stacked):
        train.append(export(work / f"train_{name}", presets, RANDOMIZED_SEED + seed, count, "randomized"))
        if held_out > 0:
            val.append(export(work / f"val_{name}", presets, RANDOMIZED_VAL_SEED + seed, held_out, "randomized"))
    return train, val


def data_manifest(seed: int, paper: int, randomized: int, held_out: int, frames: int, boxes: int,
                  clustered: int = 0, stacked: int = 0) -> dict:
    """The manifest's record of the data `training_data` made."""
    sets = []
    if paper > 0:
        sets.append({"style": "paper", "presets": list(NUT_ONLY_PRESETS), "train_seeds": [seed, seed + paper],
                     "held_out_seeds": [HELD_OUT_SEED + seed, HELD_OUT_SEED + seed + held_out]})
    for _, presets, count in randomized_sets(randomized, clustered, stacked):
        sets.append({"style": "randomized", "presets": list(presets),
                     "train_seeds": [RANDOMIZED_SEED + seed, RANDOMIZED_SEED + seed + count],
                     "held_out_seeds": [RANDOMIZED_VAL_SEED + seed, RANDOMIZED_VAL_SEED + seed + held_out]})
    return {"sets": sets, "train_frames": frames, "train_boxes": boxes,
            "never_trained_on": "the held_out style, coins and washers"}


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


def add_scene_arguments(parser, seed_help: str, randomized_help: str) -> None:
    """The options every training script takes for its simulator data:
    --seed, --scenes (paper style) and --randomized-scenes, per preset."""
    parser.add_argument("--seed", type=int, default=0, help=seed_help)
    parser.add_argument("--scenes", type=int, default=70, help="paper-style training scenes per preset")
    parser.add_argument("--randomized-scenes", type=int, default=500, help=randomized_help)
    parser.add_argument("--clustered-scenes", type=int, default=0,
                        help="randomized-style scenes of the clustered preset (crowded bins)")
    parser.add_argument("--stacked-scenes", type=int, default=0,
                        help="randomized-style scenes of the stacked preset (nuts two and three high)")
