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

import os
import subprocess
import sys

from cellrun import (WORKSPACE_X, WORKSPACE_Y, SimArm, check_records, fit_calibration,
                     render_frames, robot_of, run, scratch, trial_folder, write_config)


def main() -> None:
    bins = sys.argv[1] if len(sys.argv) > 1 else "target/release"
    server = sys.argv[2] if len(sys.argv) > 2 else "http://127.0.0.1:8080"
    lp, cell = os.path.join(bins, "latentpick"), os.path.join(bins, "latentpick-cell")
    with scratch("replay-cell-") as work:
        frames, records = os.path.join(work, "frames"), os.path.join(work, "records")
        render_frames(lp, frames)
        calibration = fit_calibration(cell, work)
        arm = SimArm(cell, work, speedup=50)
        try:
            config = os.path.join(work, "cell.toml")
            write_config(config, server, frames, arm.link, calibration, records, max_attempts=4)
            run(cell, "--config", config, stdout=subprocess.DEVNULL, timeout=300)
        finally:
            arm.close()

        report, attempts, frame_lines = check_records(trial_folder(records))
        grasps = [e for e in arm.events() if e["event"] == "grasp"]
        assert attempts, "the cell made no pick attempt"
        assert len(grasps) == len(attempts), (len(grasps), len(attempts))
        for a, g in zip(attempts, grasps):
            x, y, z = a["target_mm"]
            ex, ey = robot_of(a["pixel"])
            assert abs(x - ex) < 1e-3 and abs(y - ey) < 1e-3, (a["pixel"], a["target_mm"], (ex, ey))
            assert WORKSPACE_X[0] <= x <= WORKSPACE_X[1] and WORKSPACE_Y[0] <= y <= WORKSPACE_Y[1], a["target_mm"]
            assert abs(z - -50.0) < 1e-9, z
            assert all(abs(p - q) < 1e-3 for p, q in zip(g["at"], (x, y, z))), (g, a["target_mm"])
        print(f"replay + pty cell run: {len(attempts)} attempts, every target = calibration(grasp pixel), "
              f"inside the workspace, grasped there by the arm; {len(frame_lines)} frames recorded")


if __name__ == "__main__":
    main()
