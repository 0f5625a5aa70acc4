"""How far each attempt's template has its nut from the window's centre, by outcome.

    python3 models/eval/template_calibrated/centring.py OUT_DIR...   (needs numpy, pillow, and `latentpick serve` on 127.0.0.1:8080)

OUT_DIR is an `eval picking --out` folder with its `picking-records/`. Each
attempt's latent is rendered by `/v1/template.png`; the nut's centre is the
centroid of the pixels that differ from the border's median by more than a
quarter of the largest difference.
"""
import json, sys, glob, io, re, math, collections, urllib.request
import numpy as np
from PIL import Image
cache = {}
def offset(latent):
    key = tuple(round(v, 5) for v in latent)
    if key not in cache:
        z = ','.join(str(v) for v in latent)
        png = urllib.request.urlopen(f'http://127.0.0.1:8080/v1/template.png?z={z}').read()
        t = np.asarray(Image.open(io.BytesIO(png)).convert('L'), dtype=np.float64)
        border = np.concatenate([t[:4].ravel(), t[-4:].ravel(), t[:, :4].ravel(), t[:, -4:].ravel()])
        w = np.abs(t - np.median(border))
        w = np.where(w > 0.25 * w.max(), w, 0)
        ys, xs = np.mgrid[0:t.shape[0], 0:t.shape[1]]
        cx, cy = (w * xs).sum() / w.sum(), (w * ys).sum() / w.sum()
        c = (t.shape[1] - 1) / 2
        cache[key] = math.hypot(cx - c, cy - c)
    return cache[key]
by = collections.defaultdict(list)
for root in sys.argv[1:]:
    for f in glob.glob(root + '/picking-records/*/cem/*/attempts.jsonl'):
        for line in open(f):
            a = json.loads(line)
            if not a.get('latent'):
                continue
            kind = 'success' if a['outcome'] == 'success' else re.sub(r' \(.*', '', a['detail'])
            by[kind].append(offset(a['latent']))
for k, v in sorted(by.items(), key=lambda kv: -len(kv[1])):
    v = np.array(v)
    print(f'{k:32s} n={len(v):3d} median {np.median(v):.2f} px  p90 {np.percentile(v, 90):.2f}  share > 3 px {np.mean(v > 3):.2f}')
