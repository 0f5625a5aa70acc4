#!/usr/bin/env python3
"""Makes the simulator pictures shown in the README (src/sim/docs/*.png).

Renders two scenes (seeds 1 and 2) of each preset with `latentpick sim render`, keeps the
centre 320x240 (true scale: a nut spans about 45 px), and tiles 32 training
crops from `latentpick sim export` into one grid.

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
    print(f"wrote {2 * len(PRESETS)} scenes and a crop grid to {HERE}")


if __name__ == "__main__":
    main()
