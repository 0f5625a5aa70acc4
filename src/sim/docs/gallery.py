#!/usr/bin/env python3
"""Makes the simulator pictures shown in src/sim/README.md (src/sim/docs/*.png).

Renders two scenes (seeds 1 and 2) of each preset with `latentpick sim render`, keeps the
centre 320x240 (true scale: a nut spans about 45 px), and tiles 32 training
crops from `latentpick sim export` into one grid. Then whole frames of the
styled scenes (`--style randomized`, `held_out` and `held_out_5`, seeds 1-3 of `lighting`
and of `coins`), halved to 320x240.

Usage: gallery.py path/to/latentpick   (needs numpy and opencv; see
tests/opencv/requirements.txt)
"""

import subprocess
import sys
import tempfile
from pathlib import Path

import cv2
import numpy as np

PRESETS = ["poses", "overlap", "lighting", "coins", "washers"]
STYLES = ["randomized", "held_out", "held_out_5"]
STYLED_PRESETS = ["lighting", "coins"]
HERE = Path(__file__).resolve().parent


def main():
    binary = sys.argv[1]
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for preset in PRESETS:
            for seed in (1, 2):
                frame = tmp / f"{preset}_{seed}.png"
                subprocess.run([binary, "sim", "render", "--preset", preset, "--seed", str(seed), "--out", str(frame)],
                               check=True, stdout=subprocess.DEVNULL)
                image = cv2.imread(str(frame))
                name = f"scene_{preset}.png" if seed == 1 else f"scene_{preset}_{seed}.png"
                cv2.imwrite(str(HERE / name), image[120:360, 160:480])
        subprocess.run([binary, "sim", "export", "--presets", "poses,overlap,lighting", "--count", "3",
                        "--out", str(tmp / "data")], check=True, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL)
        crops = sorted((tmp / "data" / "crops").glob("*.png"))[:32]
        tiles = [cv2.imread(str(c), cv2.IMREAD_GRAYSCALE) for c in crops]
        rows = [np.hstack(tiles[i:i + 8]) for i in range(0, len(tiles) - len(tiles) % 8, 8)]
        cv2.imwrite(str(HERE / "training_crops.png"), np.vstack(rows))
        for style in STYLES:
            for preset in STYLED_PRESETS:
                for seed in (1, 2, 3):
                    frame = tmp / f"{style}_{preset}_{seed}.png"
                    subprocess.run([binary, "sim", "render", "--preset", preset, "--style", style, "--seed",
                                    str(seed), "--out", str(frame)], check=True, stdout=subprocess.DEVNULL)
                    image = cv2.imread(str(frame))
                    cv2.imwrite(str(HERE / f"style_{style}_{preset}_{seed}.png"),
                                cv2.resize(image, (320, 240), interpolation=cv2.INTER_AREA))
    print(f"wrote {2 * len(PRESETS)} scenes, a crop grid and "
          f"{3 * len(STYLES) * len(STYLED_PRESETS)} styled frames to {HERE}")


if __name__ == "__main__":
    main()
