"""Builds the template library of the linear-search baseline (the paper's Table 1).

    .venv-train/bin/python models/build_library.py            # the shipped library
    .venv-train/bin/python models/build_library.py --smoke    # a tiny one under models/build/smoke

Draws `--count` training crops at random (seeded) from the same export the VAE
trains on and stores them in the drawn order as `models/templates.npy`
(`uint8 [N, 64, 64]`), so the first 150, 300, 600 and 1500 are nested random
draws of that size.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np
from PIL import Image

from simdata import BUILD, MODELS, NUT_ONLY_PRESETS, export, sha256, update_manifest


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0, help="first scene seed and the draw's seed")
    parser.add_argument("--scenes", type=int, default=70, help="training scenes per preset")
    parser.add_argument("--count", type=int, default=1500, help="templates to keep")
    parser.add_argument("--smoke", action="store_true", help="tiny data; writes under models/build/smoke")
    args = parser.parse_args()
    if args.smoke:
        args.scenes, args.count = 2, 20

    work = BUILD / ("smoke" if args.smoke else "yolo")
    folder = export(work / "train", NUT_ONLY_PRESETS, args.seed, args.scenes)
    paths = sorted((folder / "crops").glob("*.png"))
    if len(paths) < args.count:
        sys.exit(f"only {len(paths)} crops in {folder}; need {args.count} (raise --scenes)")
    order = np.random.default_rng(args.seed).choice(len(paths), size=args.count, replace=False)
    crops = np.stack([np.asarray(Image.open(paths[i]).convert("L"), np.uint8) for i in order])
    out = (work if args.smoke else MODELS) / "templates.npy"
    np.save(out, crops)
    print(f"{len(crops)} templates of {len(paths)} crops -> {out}", file=sys.stderr)
    if args.smoke:
        return
    update_manifest("template_library", {
        "path": "templates.npy",
        "sha256": sha256(out),
        "format": "numpy uint8 [N, 64, 64], gray crops centred on the grasp point, in seeded random order",
        "inputs": [],
        "outputs": [{"name": "templates", "shape": [len(crops), 64, 64], "type": "uint8"}],
        "command": f"models/build_library.py --seed {args.seed} --scenes {args.scenes} --count {args.count}",
        "data": {"presets": list(NUT_ONLY_PRESETS), "train_seeds": [args.seed, args.seed + args.scenes],
                 "drawn_from": len(paths)},
    })


if __name__ == "__main__":
    main()
