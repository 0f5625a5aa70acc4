"""Pieces of a real cell run for the checks in this folder: rendered frames
for a replay camera, a calibration fitted from a pairs file, the simulated
Magician on a pseudo-terminal, a cell configuration, and record readers.
Standard library only."""

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
import tempfile

# The pairs' exact affine map, and the workspace it spans (640x480 pixels).
WORKSPACE_X, WORKSPACE_Y = (150.0, 270.0), (-80.0, 80.0)


def robot_of(pixel):
    """Robot XY (mm) of a frame pixel under the pairs' map."""
    u, v = pixel
    return (150.0 + v / 4.0, -80.0 + u / 4.0)


@contextlib.contextmanager
def scratch(prefix):
    """A fresh temporary folder for one check: removed when the check passes,
    kept (and its path printed) when it fails, for the records in it."""
    work = tempfile.mkdtemp(prefix=prefix)
    try:
        yield work
    except BaseException:
        print(f"kept for inspection: {work}", file=sys.stderr, flush=True)
        raise
    shutil.rmtree(work, ignore_errors=True)


def run(*args, **kw):
    print("+", " ".join(args), flush=True)
    return subprocess.run(args, check=True, **kw)


def read_jsonl(path):
    """Every line of a JSONL file, each of which must be whole JSON ending in a newline."""
    with open(path) as f:
        text = f.read()
    assert text == "" or text.endswith("\n"), f"{path}: the last line is cut short"
    return [json.loads(line) for line in text.splitlines() if line.strip()]


def render_frames(lp, folder, count=3, nuts=12):
    os.makedirs(folder, exist_ok=True)
    for seed in range(count):
        run(lp, "sim", "render", "--preset", "poses", "--seed", str(seed), "--nuts", str(nuts),
            "--out", os.path.join(folder, f"{seed:04}.png"), stdout=subprocess.DEVNULL)


def fit_calibration(cell, work):
    """`latentpick-cell calibrate --pairs` over points of the exact map; returns the JSON path."""
    pairs = os.path.join(work, "pairs.csv")
    with open(pairs, "w") as f:
        f.write("# u,v,x,y\n")
        for u, v in [(0, 0), (640, 0), (640, 480), (0, 480), (320, 240), (160, 360)]:
            x, y = robot_of((u, v))
            f.write(f"{u},{v},{x},{y}\n")
    calibration = os.path.join(work, "calibration.json")
    run(cell, "calibrate", "--pairs", pairs, "--kind", "affine", "--image-size", "640x480",
        "--out", calibration)
    return calibration


class SimArm:
    """`latentpick-cell sim-arm --pty LINK --log LOG` as a child process."""

    def __init__(self, cell, work, speedup):
        self.link, self.log = os.path.join(work, "magician"), os.path.join(work, "effector.jsonl")
        self.process = subprocess.Popen([cell, "sim-arm", "--pty", self.link, "--speedup", str(speedup),
                                         "--log", self.log], stdout=subprocess.PIPE, text=True)
        self.device = self.process.stdout.readline().strip()
        assert self.device.startswith("/dev/pts/"), f"sim-arm printed {self.device!r}"

    def events(self):
        return read_jsonl(self.log) if os.path.exists(self.log) else []

    def close(self):
        self.process.send_signal(signal.SIGTERM)
        self.process.wait(timeout=10)


def write_config(path, server, frames, link, calibration, records, max_attempts, mode="template"):
    with open(path, "w") as f:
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
mode = "{mode}"
max_attempts = {max_attempts}
[record]
dir = "{records}"
[status]
addr = "off"
""")


def trial_folder(records):
    (trial,) = os.listdir(records)
    return os.path.join(records, trial)


def check_records(root):
    """The records of one trial are whole: every line parses, every frame's
    image and labels exist, and trial.json counts the attempts recorded.
    Returns (report, attempts, frames)."""
    attempts = read_jsonl(os.path.join(root, "attempts.jsonl"))
    frames = read_jsonl(os.path.join(root, "frames.jsonl"))
    for line in frames:
        seq = line["seq"]
        assert os.path.getsize(os.path.join(root, "images", f"{seq:06}.png")) > 0, seq
        assert os.path.exists(os.path.join(root, "labels", f"{seq:06}.txt")), seq
    leftovers = [n for d in ("images", "labels") for n in os.listdir(os.path.join(root, d)) if n.endswith(".tmp")]
    assert not leftovers, f"half-written files: {leftovers}"
    with open(os.path.join(root, "trial.json")) as f:
        report = json.load(f)
    assert report["attempts"] == len(attempts), (report["attempts"], len(attempts))
    return report, attempts, frames
