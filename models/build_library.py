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

from simdata import BUILD, MODELS, add_scene_arguments, data_manifest, sha256, training_data, update_manifest


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_scene_arguments(parser, "first scene seed and the draw's seed",
                        "randomized-style training scenes per preset (their crops join the draw)")
    parser.add_argument("--count", type=int, default=1500, help="templates to keep")
    parser.add_argument("--smoke", action="store_true", help="tiny data; writes under models/build/smoke")
    args = parser.parse_args()
    if args.smoke:
        args.scenes, args.count = 2, 20
        args.randomized_scenes = min(args.randomized_scenes, 1)

    work = BUILD / ("smoke" if args.smoke else "yolo")
    folders, _ = training_data(work, args.seed, args.scenes, args.randomized_scenes, 0, args.clustered_scenes,
                                 args.stacked_scenes)
    paths = sorted(p for folder in folders for p in (folder / "crops").glob("*.png"))
    if len(paths) < args.count:
        sys.exit(f"only {len(paths)} crops in {', '.join(map(str, folders))}; need {args.count} (raise --scenes)")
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
        "command": f"models/build_library.py --seed {args.seed} --scenes {args.scenes} "
                   f"--randomized-scenes {args.randomized_scenes} --count {args.count}",
        "data": {**{k: v for k, v in data_manifest(args.seed, args.scenes, args.randomized_scenes, 0, 0, 0,
                                                     args.clustered_scenes, args.stacked_scenes).items()
                    if k == "sets"}, "drawn_from": len(paths)},
    })


if __name__ == "__main__":
    main()
