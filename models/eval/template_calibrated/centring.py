"""How far each attempt's template has its nut from the window's centre, by outcome.

    python3 models/eval/template_calibrated/centring.py OUT_DIR...

Needs numpy, pillow and `latentpick serve` on 127.0.0.1:8080. OUT_DIR is an
`eval picking --out` folder with its `picking-records/`, from a template-mode
row: there each attempt records the template it was matched with (a
hybrid-mode attempt records the best accepted box's template, not its own).
Each latent is rendered by `/v1/template.png`, and its nut's centre is read
two ways:

- centroid: the centroid of the pixels that differ from the border's median
  by more than a quarter of the largest difference (follows shading);
- symmetry: the centre of point symmetry, where a 36 px patch best matches
  its own 180-degree rotation (ZNCC), searched 10 px about the window's
  centre.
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


def centroid_offset(t):
    border = np.concatenate([t[:4].ravel(), t[-4:].ravel(), t[:, :4].ravel(), t[:, -4:].ravel()])
    w = np.abs(t - np.median(border))
    w = np.where(w > 0.25 * w.max(), w, 0)
    ys, xs = np.mgrid[0:t.shape[0], 0:t.shape[1]]
    c = (t.shape[1] - 1) / 2
    return math.hypot((w * xs).sum() / w.sum() - c, (w * ys).sum() / w.sum() - c)


def symmetry_offset(t, r=18, reach=10):
    n = t.shape[0]
    best = (-2.0, 0, 0)
    for dy in range(-reach, reach + 1):
        for dx in range(-reach, reach + 1):
            y0, x0 = n // 2 + dy - r, n // 2 + dx - r
            p = t[y0:y0 + 2 * r, x0:x0 + 2 * r]
            a, b = p - p.mean(), p[::-1, ::-1] - p.mean()
            d = math.sqrt((a * a).sum() * (b * b).sum())
            s = (a * b).sum() / d if d > 0 else -1.0
            if s > best[0]:
                best = (s, dx, dy)
    # The patch starting r before n//2 + d is centred at (n - 1)/2 + d (n even).
    return math.hypot(best[1], best[2])


def main():
    cache = {}
    by = collections.defaultdict(list)
    for root in sys.argv[1:]:
        for path in glob.glob(root + "/picking-records/*/cem/*/attempts.jsonl"):
            for line in open(path):
                a = json.loads(line)
                if not a.get("latent"):
                    continue
                key = tuple(a["latent"])
                if key not in cache:
                    z = ",".join(str(v) for v in a["latent"])
                    png = urllib.request.urlopen(f"http://127.0.0.1:8080/v1/template.png?z={z}").read()
                    t = np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=np.float64)
                    cache[key] = (centroid_offset(t), symmetry_offset(t))
                kind = "success" if a["outcome"] == "success" else re.sub(r" \(.*", "", a["detail"])
                by[kind].append(cache[key])
    print("outcome                          n    centroid: median, share > 3 px    symmetry: median, share > 3 px")
    for kind, v in sorted(by.items(), key=lambda kv: -len(kv[1])):
        v = np.array(v)
        print(f"{kind:32s} {len(v):3d}    {np.median(v[:, 0]):5.2f} px {np.mean(v[:, 0] > 3):5.0%}"
              f"               {np.median(v[:, 1]):5.2f} px {np.mean(v[:, 1] > 3):5.0%}")


if __name__ == "__main__":
    main()
