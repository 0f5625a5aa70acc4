"""How point symmetric each attempt's template is, by the attempt's outcome.

    python3 models/eval/template_symmetry/by_outcome.py OUT_DIR...

Needs numpy, pillow and `latentpick serve` on 127.0.0.1:8080. OUT_DIR is an
`eval picking --out` folder with its `picking-records/`, from a template-mode
row (a hybrid-mode attempt records the best accepted box's template, not its
own). Each latent is rendered by `/v1/template.png` and scored as the server
scores `template_symmetry` (`src/kernels/src/symmetry.rs`): the ZNCC of the
middle 36 px with their 180-degree rotation, about the best point within
3 px of the window's centre (here on the 8-bit PNG, so to about 0.01).
"""
import collections
import glob
import io
import json
import math
import re
import sys
import urllib.request

import numpy as np
from PIL import Image


def symmetry(t, half=18, reach=3):
    n = t.shape[0]
    best = -1.0
    for dy in range(-reach, reach + 1):
        for dx in range(-reach, reach + 1):
            y0, x0 = n // 2 + dy - half, n // 2 + dx - half
            p = t[y0:y0 + 2 * half, x0:x0 + 2 * half]
            a, b = p - p.mean(), p[::-1, ::-1] - p.mean()
            d = math.sqrt((a * a).sum() * (b * b).sum())
            best = max(best, (a * b).sum() / d if d > 0 else -1.0)
    return best


def main():
    cache = {}
    for root in sys.argv[1:]:
        by = collections.defaultdict(list)
        for path in sorted(glob.glob(root + "/picking-records/*/cem/*/attempts.jsonl")):
            for line in open(path):
                a = json.loads(line)
                if not a.get("latent"):
                    continue
                key = tuple(a["latent"])
                if key not in cache:
                    z = ",".join(str(v) for v in key)
                    png = urllib.request.urlopen(f"http://127.0.0.1:8080/v1/template.png?z={z}").read()
                    cache[key] = symmetry(np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=np.float64))
                kind = "success" if a["outcome"] == "success" else re.sub(r" \(.*", "", a["detail"])
                by[kind].append(cache[key])
        print(root)
        print("  outcome                        n    median   min   share < 0.6")
        for kind, v in sorted(by.items(), key=lambda kv: -len(kv[1])):
            v = np.array(v)
            print(f"  {kind:28s} {len(v):4d}    {np.median(v):.2f}   {v.min():5.2f}   {np.mean(v < 0.6):4.0%}")


if __name__ == "__main__":
    main()
