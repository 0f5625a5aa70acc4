"""How point symmetric each attempt's template is, by the attempt's outcome.

    python3 models/eval/template_symmetry/by_outcome.py OUT_DIR...

Needs numpy, pillow and `latentpick serve` on 127.0.0.1:8080. OUT_DIR is an
`eval picking --out` folder with its `picking-records/`. An attempt recorded
with its template's `template_symmetry` (cells since the per-box symmetry;
in hybrid mode the picked box's own template) counts at that value. An
older attempt's latent is rendered by `/v1/template.png` and scored as the
server scores `template_symmetry` (`src/kernels/src/symmetry.rs`): the ZNCC
of the middle 36 px with their 180-degree rotation, as they are or with
the half darker (or brighter) than their median clipped to it, whichever
is highest, about the best point within 3 px of the window's centre (here
on the 8-bit PNG, so to about 0.01). Older hybrid records carry only the
best accepted box's latent, not the picked box's, and are skipped.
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
    """ZNCC of the patch `p` and its 180-degree rotation (-1 when flat)."""
    a, b = p - p.mean(), p[::-1, ::-1] - p.mean()
    d = math.sqrt((a * a).sum() * (b * b).sum())
    return (a * b).sum() / d if d > 0 else -1.0


def best_over_centres(t, measure, half=18, reach=3):
    """The best `measure` of the 2*half px patch about centres within `reach` px of `t`'s."""
    n = t.shape[0]
    return max(
        measure(t[n // 2 + dy - half:n // 2 + dy + half, n // 2 + dx - half:n // 2 + dx + half])
        for dy in range(-reach, reach + 1)
        for dx in range(-reach, reach + 1)
    )


def clipped_zsym(p):
    """The best of `zsym` of `p`, of `p` with its dark half raised to its median, and with its bright half lowered to it."""
    m = np.median(p)
    return max(zsym(p), zsym(np.maximum(p, m)), zsym(np.minimum(p, m)))


def symmetry(t):
    """The server's `template_symmetry` of the template `t`."""
    return best_over_centres(t, clipped_zsym)


def render(latent):
    """The template of `latent`, as `/v1/template.png` draws it, in 0..255."""
    z = ",".join(str(v) for v in latent)
    png = urllib.request.urlopen(f"http://127.0.0.1:8080/v1/template.png?z={z}").read()
    return np.asarray(Image.open(io.BytesIO(png)).convert("L"), dtype=np.float64)


def scores_by_outcome(root, score, cache, recorded=False):
    """`score` of each attempt's template under `root`, by outcome.

    With `recorded`, an attempt's recorded `template_symmetry` stands in for
    `score` where it has one, and an attempt with neither that nor a
    template-mode latent is skipped. `cache` keeps each latent's score
    across calls."""
    by = collections.defaultdict(list)
    for path in sorted(glob.glob(root + "/picking-records/*/*/*/attempts.jsonl")):
        hybrid = "/hybrid-" in path
        for line in open(path):
            a = json.loads(line)
            if recorded and a.get("template_symmetry") is not None:
                value = a["template_symmetry"]
            elif a.get("latent") and not hybrid:
                key = tuple(a["latent"])
                if key not in cache:
                    cache[key] = score(render(key))
                value = cache[key]
            else:
                continue
            kind = "success" if a["outcome"] == "success" else re.sub(r" \(.*", "", a["detail"])
            by[kind].append(value)
    return sorted(by.items(), key=lambda kv: -len(kv[1]))


def main():
    cache = {}
    for root in sys.argv[1:]:
        print(root)
        print("  outcome                        n    median   min   share < 0.6")
        for kind, v in scores_by_outcome(root, symmetry, cache, recorded=True):
            v = np.array(v)
            print(f"  {kind:28s} {len(v):4d}    {np.median(v):.2f}   {v.min():5.2f}   {np.mean(v < 0.6):4.0%}")


if __name__ == "__main__":
    main()
