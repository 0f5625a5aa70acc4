"""Faults with the server and the cell as separate processes.

    python3 tests/dobot/two_process_faults.py target/release

1. The server killed with SIGKILL mid-trial and restarted: a simulated cell
   (`latentpick-cell`, its own simulated bin and arm) waits through the gap
   and finishes its trial. Counted: picks on a stale frame (an attempt whose
   frame was older than pick.max_frame_age_ms when the arm was sent: must be
   0), lost records (attempts the report counts but attempts.jsonl lacks,
   lines cut short, frames naming missing images: must be 0).
2. The cell stopped with SIGTERM mid-motion: a cell with a replay camera and
   the simulated Magician on a pty (real-time motion), signalled while the
   arm carries a nut to the container. The arm must get a queue stop at once
   and run nothing after it; the cell exits 0 with its records whole and
   trial.json saying "interrupted: the arm was stopped where it was".

Uses its own ports (18181 HTTP, 18182 gRPC), so it runs beside other servers.
"""

import os
import signal
import subprocess
import sys
import time

from cellrun import (SimArm, check_records, fit_calibration, read_jsonl, render_frames, scratch, trial_folder,
                     write_config)

HTTP, GRPC = "127.0.0.1:18181", "127.0.0.1:18182"
MAX_FRAME_AGE_S = 3.0  # pick.max_frame_age_ms's default


def start_server(lp):
    env = dict(os.environ, LATENTPICK_HTTP_ADDR=HTTP, LATENTPICK_GRPC_ADDR=GRPC)
    return subprocess.Popen([lp, "serve"], env=env, stderr=subprocess.DEVNULL)


def wait_for(condition, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while not condition():
        assert time.monotonic() < deadline, f"timed out waiting for {what}"
        time.sleep(0.05)


def lines(path):
    return len(read_jsonl(path)) if os.path.exists(path) else 0


def server_killed_mid_trial(lp, cell, work):
    records = os.path.join(work, "records-kill")
    server = start_server(lp)
    trial = subprocess.Popen([cell, "--server", f"http://{HTTP}", "--status-addr", "off", "--max-attempts", "10",
                              "--record-dir", records], stdout=subprocess.DEVNULL,
                             env=dict(os.environ, RUST_LOG="error"))  # the retries' warnings are expected
    try:
        attempts_file = lambda: os.path.join(trial_folder(records), "attempts.jsonl")
        wait_for(lambda: os.path.isdir(records) and os.listdir(records) and lines(attempts_file()) >= 2,
                 180, "two attempts")
        server.send_signal(signal.SIGKILL)
        server.wait()
        killed_at = lines(attempts_file())
        print(f"server killed (SIGKILL) after {killed_at} attempts; restarting it in 4 s")
        time.sleep(4)
        server = start_server(lp)
        assert trial.wait(timeout=300) == 0, f"the cell exited with {trial.returncode}"
    finally:
        server.kill()
        server.wait()
        if trial.poll() is None:
            trial.kill()
    report, attempts, frames = check_records(trial_folder(records))
    stale_picks = sum(1 for a in attempts if a["frame_age"] > MAX_FRAME_AGE_S)
    seqs = {f["seq"] for f in frames}
    unrecorded = sum(1 for a in attempts if a["frame_seq"] not in seqs)
    lost = report["attempts"] - len(attempts) + unrecorded
    print(f"  attempts {len(attempts)} ({killed_at} before the kill), server retries {report['server_retries']}, "
          f"stale frames discarded {report['stale_discarded']}; picks on stale frames: {stale_picks}; "
          f"lost records: {lost}")
    assert len(attempts) > killed_at, "the cell resumed and picked after the restart"
    assert report["server_retries"] >= 1, "the cell noticed the server was gone"
    assert stale_picks == 0 and lost == 0


def cell_stopped_mid_motion(lp, cell, work):
    frames, records = os.path.join(work, "frames"), os.path.join(work, "records-term")
    render_frames(lp, frames)
    calibration = fit_calibration(cell, work)
    server = start_server(lp)
    arm = SimArm(cell, work, speedup=1)
    try:
        config = os.path.join(work, "cell.toml")
        write_config(config, f"http://{HTTP}", frames, arm.link, calibration, records, max_attempts=10)
        trial = subprocess.Popen([cell, "--config", config], stdout=subprocess.DEVNULL)
        wait_for(lambda: any(e["event"] == "grasp" for e in arm.events()), 120, "the first grasp")
        time.sleep(0.3)  # on the way to the container
        signalled = time.monotonic()
        trial.send_signal(signal.SIGTERM)
        code = trial.wait(timeout=30)
        took = time.monotonic() - signalled
        time.sleep(1.0)  # anything the arm still ran would show now
        events = arm.events()
    finally:
        arm.close()
        server.kill()
        server.wait()
    assert code == 0, f"the cell exited with {code} on SIGTERM"
    kinds = [e["event"] for e in events]
    assert "stop" in kinds, f"the arm got no stop: {events}"
    stop = kinds.index("stop")
    assert kinds[:stop] == ["grasp"], f"signalled between grasp and release: {events}"
    assert stop == len(kinds) - 1, f"the arm ran on after the stop: {events}"
    assert events[stop]["pending"] >= 1, f"the place was still queued: {events[stop]}"
    report, attempts, _ = check_records(trial_folder(records))
    assert report["stopped"].startswith("interrupted: the arm was stopped"), report["stopped"]
    print(f"  SIGTERM mid-motion: exit 0 in {took:.2f} s, the arm stopped at {events[stop]['at']} with "
          f"{events[stop]['pending']} commands dropped, records whole ({len(attempts)} attempts), "
          f"trial.json: {report['stopped']!r}")


def main() -> None:
    bins = sys.argv[1] if len(sys.argv) > 1 else "target/release"
    lp, cell = os.path.join(bins, "latentpick"), os.path.join(bins, "latentpick-cell")
    with scratch("two-process-") as work:
        server_killed_mid_trial(lp, cell, work)
        cell_stopped_mid_motion(lp, cell, work)
        print("two-process faults: passed")


if __name__ == "__main__":
    main()
