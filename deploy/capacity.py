"""How many cells one server core carries: server CPU time per pick cycle.

    cargo build --release -p latentpick -p cell
    python3 deploy/capacity.py [--trials 2] [--workers 2]

Starts `latentpick serve` (release build, this checkout's models), runs
simulated cells one trial at a time against it in template mode (§4.1:
`/v1/match` every frame, `/v1/template` when the score drops) and in hybrid
mode (§4.2: `/v1/refine` every frame), and reads the server's CPU time
(utime + stime of the process) before and after each trial. Prints, per
mode: server CPU seconds per frame and per pick attempt, the cell's own CPU
per attempt and its peak RSS, and the cells one server core carries at 70 %
utilisation when each cell picks 220 times an hour (the paper's rate, one
cycle every 16.4 s). Python standard library only.
"""

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
import urllib.request

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TICKS = os.sysconf("SC_CLK_TCK")
CYCLE_S = 3600 / 220
UTILISATION = 0.7


def cpu_seconds(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS  # utime, stime


def rss_mib(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return 0.0


def wait_ready(url: str, server: subprocess.Popen) -> None:
    deadline = time.time() + 60
    while time.time() < deadline:
        if server.poll() is not None:
            sys.exit("the server exited while loading")
        try:
            with urllib.request.urlopen(url + "/readyz", timeout=1) as r:
                if r.status == 200:
                    return
        except OSError:
            time.sleep(0.2)
    sys.exit("the server never became ready")


def run_cell(cell: str, url: str, mode: str, seed: int, attempts: int) -> tuple[dict, float, float]:
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    out = subprocess.run(
        [cell, "run", "--server", url, "--mode", mode, "--sim-seed", str(seed),
         "--max-attempts", str(attempts), "--status-addr", "off"],
        check=False, capture_output=True, text=True,
    )
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode != 0:
        sys.exit(f"cell failed ({out.returncode}):\n{out.stderr[-2000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return json.loads(out.stdout), cpu, after.ru_maxrss / 1024


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--trials", type=int, default=2, help="trials per mode (seeds 1..N)")
    p.add_argument("--attempts", type=int, default=25, help="most pick attempts per trial")
    p.add_argument("--workers", type=int, default=2, help="server engine workers")
    p.add_argument("--port", type=int, default=18090)
    a = p.parse_args()
    exe = os.path.join(REPO, "target", "release")
    server_bin, cell_bin = os.path.join(exe, "latentpick"), os.path.join(exe, "latentpick-cell")
    for b in (server_bin, cell_bin):
        if not os.path.exists(b):
            sys.exit(f"{b} missing: cargo build --release -p latentpick -p cell")
    url = f"http://127.0.0.1:{a.port}"
    env = dict(os.environ, LATENTPICK_HTTP_ADDR=f"127.0.0.1:{a.port}",
               LATENTPICK_GRPC_ADDR=f"127.0.0.1:{a.port + 1}", LATENTPICK_WORKERS=str(a.workers),
               RUST_LOG="warn")
    server = subprocess.Popen([server_bin, "serve"], env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        wait_ready(url, server)
        idle_rss = rss_mib(server.pid)
        rows = []
        for mode in ("template", "hybrid"):
            per_attempt, per_frame, cell_cpu, cell_rss, pph = [], [], [], [], []
            for seed in range(1, a.trials + 1):
                start = cpu_seconds(server.pid)
                report, cpu, max_rss = run_cell(cell_bin, url, mode, seed, a.attempts)
                used = cpu_seconds(server.pid) - start
                n, frames = max(report["attempts"], 1), max(report["frames"], 1)
                per_attempt.append(used / n)
                per_frame.append(used / frames)
                cell_cpu.append(cpu / n)
                cell_rss.append(max_rss)
                if report.get("picks_per_hour"):
                    pph.append(report["picks_per_hour"])
                print(f"{mode} seed {seed}: {report['attempts']} attempts, {report['frames']} frames, "
                      f"{report['template_updates']} updates, server {used:.2f} CPU s", file=sys.stderr)
            s = statistics.median(per_attempt)
            rows.append((mode, statistics.median(per_frame), s, statistics.median(cell_cpu), max(cell_rss),
                         statistics.median(pph) if pph else float("nan"), UTILISATION * CYCLE_S / s))
        print(f"\nserver: {a.workers} workers; RSS {idle_rss:.0f} MiB loaded, {rss_mib(server.pid):.0f} MiB after; "
              f"{a.trials} trials x up to {a.attempts} attempts per mode\n")
        print("| mode | server CPU / frame | server CPU / attempt | cell CPU / attempt | cell peak RSS "
              "| simulated picks/h | cells per server core (220 picks/h, 70 %) |")
        print("|---|---|---|---|---|---|---|")
        for mode, f, s, c, r, pph, cells in rows:
            print(f"| {mode} | {f * 1000:.0f} ms | {s * 1000:.0f} ms | {c * 1000:.0f} ms | {r:.0f} MiB "
                  f"| {pph:.0f} | {cells:.0f} |")
    finally:
        server.terminate()
        server.wait(timeout=30)


if __name__ == "__main__":
    main()
