"""A real cell on frames from a renderer no model was trained or tuned on.

    python3 tests/dobot/out_of_style_replay_check.py [BINS] [SERVER_URL]

The situation issue 17 opened with: run as a cell over another renderer's
bin scenes (Blender Cycles, `models/eval/blender/`), the loop made no pick
attempt, because the seal floor tuned on our presets refused every
candidate. This check runs `latentpick-cell` on its defaults, in template
mode and in hybrid mode, as a fresh cell on each of those frames: the
replay camera shows the one frame, the simulated Magician listens on a pty,
and the calibration is that frame's own (pairs of its pixels and robot mm
at its camera's scale, inside the arm's reach). It asserts, per mode, that
the cell attempts a pick on every frame within 3 frames, and that the
attempts land on graspable nuts (within the simulated cup's 4 mm of a
graspable nut's grasp point in the frame's truth) at least 80 % of the
time. The frames used are those whose camera's footprint fits inside the
arm's reach (3.0 px/mm or more); each figure is printed.

Needs a running server (`latentpick serve`) at SERVER_URL.
"""

import glob
import json
import math
import os
import subprocess
import sys

from cellrun import SimArm, read_jsonl, run, scratch, trial_folder, write_config

BLENDER = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "models", "eval", "blender")
# The simulated Magician's XY reach (130-320 mm) less a margin; the frame's
# top edge sits at x = NEAR_X_MM in front of the arm, centred on y = 0.
NEAR_X_MM, REACH_MM = 140.0, 315.0
MIN_PIXELS_PER_MM = 3.0
GRASP_TOLERANCE_MM = 4.0
MODES = ("template", "hybrid")


def robot_of(pixel, ppmm):
    u, v = pixel
    return (NEAR_X_MM + v / ppmm, (u - 320.0) / ppmm)


def write_pairs(path, ppmm):
    """Pairs of the frame's exact affine map over the part of it inside the reach."""
    half_width = 320.0 / ppmm
    far_x = min(NEAR_X_MM + 480.0 / ppmm, math.sqrt(REACH_MM ** 2 - half_width ** 2))
    v_max = (far_x - NEAR_X_MM) * ppmm
    with open(path, "w") as f:
        f.write("# u,v,x,y\n")
        for u, v in [(0, 0), (640, 0), (640, v_max), (0, v_max), (320, v_max / 2)]:
            x, y = robot_of((u, v), ppmm)
            f.write(f"{u},{v},{x},{y}\n")


def one_frame(cell, server, png, mode, work):
    """A fresh cell on one frame: (frame of its first attempt or None, distance in mm to the nearest graspable nut)."""
    with open(png[:-4] + ".json") as f:
        truth = json.load(f)
    ppmm = truth["pixels_per_mm"]
    frames, records = os.path.join(work, "frames"), os.path.join(work, "records")
    os.makedirs(frames)
    os.symlink(os.path.abspath(png), os.path.join(frames, "0000.png"))
    pairs, calibration = os.path.join(work, "pairs.csv"), os.path.join(work, "calibration.json")
    write_pairs(pairs, ppmm)
    run(cell, "calibrate", "--pairs", pairs, "--kind", "affine", "--image-size", "640x480",
        "--out", calibration, stdout=subprocess.DEVNULL)
    arm = SimArm(cell, work, speedup=50)
    try:
        config = os.path.join(work, "cell.toml")
        write_config(config, server, frames, arm.link, calibration, records, max_attempts=1, mode=mode)
        # The trial ends at its one attempt, or after 5 frames below threshold.
        run(cell, "--config", config, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=300)
    finally:
        arm.close()
    attempts = read_jsonl(os.path.join(trial_folder(records), "attempts.jsonl"))
    if not attempts:
        return None, None
    u, v = attempts[0]["pixel"]
    nuts = [p["grasp_px"] for p in truth["parts"] if p["class"] == "nut" and p["graspable"]]
    nearest_px = min(math.hypot(u - gu, v - gv) for gu, gv in nuts)
    return attempts[0]["frame_seq"], nearest_px / ppmm


def main() -> None:
    bins = sys.argv[1] if len(sys.argv) > 1 else "target/release"
    server = sys.argv[2] if len(sys.argv) > 2 else "http://127.0.0.1:8080"
    cell = os.path.join(bins, "latentpick-cell")
    pngs = []
    for png in sorted(glob.glob(os.path.join(BLENDER, "*", "*.png"))):
        with open(png[:-4] + ".json") as f:
            if json.load(f)["pixels_per_mm"] >= MIN_PIXELS_PER_MM:
                pngs.append(png)
    assert len(pngs) >= 10, f"only {len(pngs)} frames at {MIN_PIXELS_PER_MM} px/mm or more in {BLENDER}"
    failures = []
    for mode in MODES:
        results = []
        for png in pngs:
            with scratch("out-of-style-cell-") as work:
                results.append(one_frame(cell, server, png, mode, work))
        missed = [os.path.relpath(p, BLENDER) for p, (seq, _) in zip(pngs, results) if seq is None or seq > 3]
        on_nut = sum(1 for seq, d in results if seq is not None and d <= GRASP_TOLERANCE_MM)
        attempted = sum(1 for seq, _ in results if seq is not None)
        share = on_nut / max(attempted, 1)
        worst = max((seq for seq, _ in results if seq is not None), default=None)
        print(f"{mode}: a pick attempted on {attempted} of {len(pngs)} frames (latest on frame {worst}), "
              f"{on_nut} of them within {GRASP_TOLERANCE_MM:.0f} mm of a graspable nut's grasp point ({share:.0%})",
              flush=True)
        if missed:
            failures.append(f"{mode}: no attempt within 3 frames on {missed}")
        if share < 0.8:
            failures.append(f"{mode}: {on_nut} of {attempted} attempts on a graspable nut, under 80 %")
    assert not failures, "; ".join(failures)
    print("out-of-style replay check: passed")


if __name__ == "__main__":
    main()
