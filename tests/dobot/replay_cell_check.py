"""A real cell run end to end over a tty: replayed frames, a calibration from
a pairs file, and the simulated Magician on a pseudo-terminal as the arm.

    python3 tests/dobot/replay_cell_check.py target/release http://127.0.0.1:8080

Needs a server at the URL. Renders 3 bin frames with `latentpick sim render`,
fits a calibration with `latentpick-cell calibrate --pairs` (an exact affine
map: robot = (150 + v/4, -80 + u/4) mm), starts `latentpick-cell sim-arm
--pty LINK --log LOG`, and runs `latentpick-cell` with camera.source =
"replay:DIR" and robot.port = LINK: the real daemon path (open_serial, the
driver, the replay camera), nothing simulated but the arm's far end.

Then checks, for every attempt: the target sent is the calibration of its
grasp pixel; it lies inside the workspace; the arm grasped exactly there
(its effector log, in the same order); and the records are complete (every
frame line names an image and labels that exist, trial.json agrees).
"""

import json
import os
import signal
import subprocess
import sys
import tempfile

WORKSPACE_X, WORKSPACE_Y = (150.0, 270.0), (-80.0, 80.0)


def robot_of(pixel):
    u, v = pixel
    return (150.0 + v / 4.0, -80.0 + u / 4.0)


def run(*args, **kw):
    print("+", " ".join(args), flush=True)
    return subprocess.run(args, check=True, **kw)


def read_jsonl(path):
    with open(path) as f:
        return [json.loads(line) for line in f if line.strip()]


def main() -> None:
    bins = sys.argv[1] if len(sys.argv) > 1 else "target/release"
    server = sys.argv[2] if len(sys.argv) > 2 else "http://127.0.0.1:8080"
    lp, cell = os.path.join(bins, "latentpick"), os.path.join(bins, "latentpick-cell")
    work = tempfile.mkdtemp(prefix="replay-cell-")
    frames, records = os.path.join(work, "frames"), os.path.join(work, "records")
    os.makedirs(frames)
    for seed in range(3):
        run(lp, "sim", "render", "--preset", "poses", "--seed", str(seed), "--nuts", "12",
            "--out", os.path.join(frames, f"{seed:04}.png"), stdout=subprocess.DEVNULL)

    pairs = os.path.join(work, "pairs.csv")
    with open(pairs, "w") as f:
        f.write("# u,v,x,y\n")
        for u, v in [(0, 0), (640, 0), (640, 480), (0, 480), (320, 240), (160, 360)]:
            x, y = robot_of((u, v))
            f.write(f"{u},{v},{x},{y}\n")
    calibration = os.path.join(work, "calibration.json")
    run(cell, "calibrate", "--pairs", pairs, "--kind", "affine", "--image-size", "640x480",
        "--out", calibration)

    link, log = os.path.join(work, "magician"), os.path.join(work, "effector.jsonl")
    arm = subprocess.Popen([cell, "sim-arm", "--pty", link, "--speedup", "50", "--log", log],
                           stdout=subprocess.PIPE, text=True)
    try:
        device = arm.stdout.readline().strip()
        assert device.startswith("/dev/pts/"), device
        config = os.path.join(work, "cell.toml")
        with open(config, "w") as f:
            f.write(f"""
[server]
url = "{server}"
[camera]
source = "replay:{frames}"
repeat = true
side_by_side = false
[robot]
port = "{link}"
pick_z_mm = -50.0
reply_timeout_ms = 1000
[calibration]
file = "{calibration}"
[pick]
mode = "template"
max_attempts = 4
[record]
dir = "{records}"
[status]
addr = "off"
""")
        run(cell, "--config", config, stdout=subprocess.DEVNULL, timeout=300)
    finally:
        arm.send_signal(signal.SIGTERM)
        arm.wait(timeout=10)

    (trial,) = os.listdir(records)
    root = os.path.join(records, trial)
    attempts = read_jsonl(os.path.join(root, "attempts.jsonl"))
    grasps = [e for e in read_jsonl(log) if e["event"] == "grasp"]
    assert attempts, "the cell made no pick attempt"
    assert len(grasps) == len(attempts), (len(grasps), len(attempts))
    for a, g in zip(attempts, grasps):
        x, y, z = a["target_mm"]
        ex, ey = robot_of(a["pixel"])
        assert abs(x - ex) < 1e-3 and abs(y - ey) < 1e-3, (a["pixel"], a["target_mm"], (ex, ey))
        assert WORKSPACE_X[0] <= x <= WORKSPACE_X[1] and WORKSPACE_Y[0] <= y <= WORKSPACE_Y[1], a["target_mm"]
        assert abs(z - -50.0) < 1e-9, z
        assert all(abs(p - q) < 1e-3 for p, q in zip(g["at"], (x, y, z))), (g, a["target_mm"])
    frame_lines = read_jsonl(os.path.join(root, "frames.jsonl"))
    assert frame_lines, "no frame recorded"
    for line in frame_lines:
        seq = line["seq"]
        assert os.path.getsize(os.path.join(root, "images", f"{seq:06}.png")) > 0, seq
        assert os.path.exists(os.path.join(root, "labels", f"{seq:06}.txt")), seq
    with open(os.path.join(root, "trial.json")) as f:
        report = json.load(f)
    assert report["attempts"] == len(attempts), (report["attempts"], len(attempts))
    print(f"replay + pty cell run: {len(attempts)} attempts, every target = calibration(grasp pixel), "
          f"inside the workspace, grasped there by the arm; {len(frame_lines)} frames recorded")


if __name__ == "__main__":
    main()
