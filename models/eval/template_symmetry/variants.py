"""Candidate symmetry measures, by attempt outcome (what might replace `template_symmetry`).

    python3 models/eval/template_symmetry/variants.py OUT_DIR...

Needs numpy, pillow and `latentpick serve` on 127.0.0.1:8080, and
`picking-records/` in each OUT_DIR; it reads them with `by_outcome.py`. Each measure
is the best over centres within 3 px of the window's centre of the ZNCC of
a 36 px patch with its 180-degree rotation, taken of:
- plain: the patch (what the server reported until best_of_three);
- clip_dark: the patch with everything darker than its median raised to it
  (a cast shadow is dark);
- clip_bright: everything brighter than its median lowered to it;
- best_clip: the better of those two (a nut may be the bright or the dark
  part of its template);
- best_of_three: the best of plain, clip_dark and clip_bright (what the
  server reports now);
- rank: the patch's pixel ranks.
"""
import sys

import numpy as np

from by_outcome import best_over_centres, clipped_zsym, scores_by_outcome, zsym


MEASURES = {
    "plain": zsym,
    "clip_dark": lambda p: zsym(np.maximum(p, np.median(p))),
    "clip_bright": lambda p: zsym(np.minimum(p, np.median(p))),
    "best_clip": lambda p: max(zsym(np.maximum(p, np.median(p))), zsym(np.minimum(p, np.median(p)))),
    "best_of_three": clipped_zsym,
    "rank": lambda p: zsym(np.argsort(np.argsort(p.ravel())).reshape(p.shape).astype(float)),
}


def main():
    cache = {}
    every = lambda t: {name: best_over_centres(t, m) for name, m in MEASURES.items()}
    for root in sys.argv[1:]:
        print(root)
        for kind, v in scores_by_outcome(root, every, cache):
            cells = "  ".join(
                f"{name} {np.median([x[name] for x in v]):.2f} ({np.mean([x[name] < 0.6 for x in v]):.0%})"
                for name in MEASURES
            )
            print(f"  {kind:28s} {len(v):4d}  median (share < 0.6): {cells}")


if __name__ == "__main__":
    main()
