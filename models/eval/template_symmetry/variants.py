"""Candidate symmetry measures, by attempt outcome (what might replace `template_symmetry`).

    python3 models/eval/template_symmetry/variants.py OUT_DIR...

Needs numpy, pillow and `latentpick serve` on 127.0.0.1:8080, and
`picking-records/` in each OUT_DIR, as `by_outcome.py` does. Each measure
is the best over centres within 3 px of the window's centre of the ZNCC of
a 36 px patch with its 180-degree rotation, taken of:
- plain: the patch (what the server reports);
- clip_dark: the patch with everything darker than its median raised to it
  (a cast shadow is dark);
- clip_bright: everything brighter than its median lowered to it;
- best_clip: the better of those two (a nut may be the bright or the dark
  part of its template);
- rank: the patch's pixel ranks.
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


def zsym(p):
    a, b = p - p.mean(), p[::-1, ::-1] - p.mean()
    d = math.sqrt((a * a).sum() * (b * b).sum())
    return (a * b).sum() / d if d > 0 else -1.0


MEASURES = {
    "plain": zsym,
    "clip_dark": lambda p: zsym(np.maximum(p, np.median(p))),
    "clip_bright": lambda p: zsym(np.minimum(p, np.median(p))),
    "best_clip": lambda p: max(zsym(np.maximum(p, np.median(p))), zsym(np.minimum(p, np.median(p)))),
    "rank": lambda p: zsym(np.argsort(np.argsort(p.ravel())).reshape(p.shape).astype(float)),
}


def best_over_centres(t, measure, half=18, reach=3):
    n = t.shape[0]
    return max(
        measure(t[n // 2 + dy - half:n // 2 + dy + half, n // 2 + dx - half:n // 2 + dx + half])
        for dy in range(-reach, reach + 1)
        for dx in range(-reach, reach + 1)
    )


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
                    t = np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=np.float64)
                    cache[key] = {name: best_over_centres(t, m) for name, m in MEASURES.items()}
                kind = "success" if a["outcome"] == "success" else re.sub(r" \(.*", "", a["detail"])
                by[kind].append(cache[key])
        print(root)
        for kind, v in sorted(by.items(), key=lambda kv: -len(kv[1])):
            cells = "  ".join(
                f"{name} {np.median([x[name] for x in v]):.2f} ({np.mean([x[name] < 0.6 for x in v]):.0%})"
                for name in MEASURES
            )
            print(f"  {kind:28s} {len(v):4d}  median (share < 0.6): {cells}")


if __name__ == "__main__":
    main()
