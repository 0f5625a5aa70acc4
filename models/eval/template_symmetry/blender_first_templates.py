"""The symmetry of a fresh cell's first template on each Blender frame.

    python3 models/eval/template_symmetry/blender_first_templates.py

Needs `latentpick serve` on 127.0.0.1:8080. Posts each frame of
`models/eval/blender/{coins,washers}/` to `/v1/template?seed=1` (one CEM
search from scratch, the server's defaults, as a cell's first frame asks)
and prints the answer's `template_symmetry` and `best_score`, then how many
frames read under 0.6. Standard library only.
"""
import glob
import json
import os
import urllib.request

ROOT = os.path.join(os.path.dirname(__file__), "..", "blender")


def first_template(png):
    """The server's answer to one `/v1/template` search from scratch on `png`."""
    request = urllib.request.Request(
        "http://127.0.0.1:8080/v1/template?seed=1", data=png, headers={"content-type": "image/png"}
    )
    return json.load(urllib.request.urlopen(request))


def main():
    under = []
    frames = sorted(glob.glob(os.path.join(ROOT, "*", "*.png")))
    for path in frames:
        answer = first_template(open(path, "rb").read())
        name = os.path.relpath(path, ROOT)
        symmetry = answer["template_symmetry"]
        print(f"{name:18s} symmetry {symmetry:5.2f}  best score {answer['best_score']:.3f}")
        if symmetry < 0.6:
            under.append(name)
    print(f"{len(under)} of {len(frames)} under 0.6: {', '.join(under) or 'none'}")


if __name__ == "__main__":
    main()
