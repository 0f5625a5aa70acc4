"""A minimal latentpick client: update the template on a frame, then refine YOLO's boxes.

    python3 api/examples/client.py frame.png [http://localhost:8080]

Needs only `requests` (pip install requests). The template travels as its
4-float latent: keep the one /v1/template returns and send it back with the
next request; the server keeps nothing between requests.
"""

import sys

import requests


def main() -> None:
    frame_path = sys.argv[1]
    base = sys.argv[2] if len(sys.argv) > 2 else "http://localhost:8080"
    headers = {"Content-Type": "image/png"}
    # Optional: headers["Authorization"] = "Bearer <token>" when the server has API keys.
    with open(frame_path, "rb") as f:
        frame = f.read()

    update = requests.post(f"{base}/v1/template", params={"strategy": "cem"}, data=frame, headers=headers, timeout=30)
    update.raise_for_status()
    t = update.json()
    latent = t["latent"]
    print(f"template: latent {latent}, best score {t['best_score']:.3f}, {len(t['detections'])} peaks")
    if t["detections"]:
        target = t["detections"][0]
        print(f"pick target at {target['center']} (score {target['score']:.3f})")

    # Match the same template again (e.g. on the next frame), passing the latent back.
    again = requests.post(f"{base}/v1/match", params={"latent": ",".join(map(str, latent))},
                          data=frame, headers=headers, timeout=30)
    again.raise_for_status()
    print(f"match: best score {again.json()['best_score']:.3f}")

    refine = requests.post(f"{base}/v1/refine", params={"strategy": "cem_warm"}, data=frame, headers=headers, timeout=30)
    if refine.status_code != 200:
        error = refine.json()["error"]
        sys.exit(f"refine failed: {refine.status_code} {error['code']}: {error['message']}")
    r = refine.json()
    kept = [d for d in r["detections"] if d["accepted"]]
    print(f"refine: {len(r['detections'])} proposals, {len(kept)} accepted, {r['timings']['total_ms']:.0f} ms")
    for d in kept[:5]:
        print(f"  box {[round(v) for v in d['box']]}: YOLO {d['yolo_confidence']:.2f} -> match {d['match_score']:.3f}")


if __name__ == "__main__":
    main()
