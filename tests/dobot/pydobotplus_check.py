"""Someone else's reading of the Dobot protocol against our simulated arm.

    python3 tests/dobot/pydobotplus_check.py target/release/latentpick-cell

Starts `latentpick-cell sim-arm --pty LINK` (the simulated Magician on a
pseudo-terminal), then drives it with pydobotplus (PyPI), which opens LINK
with pyserial as it would open the arm's USB port: its start-up (queue start
and clear, the PTP parameters, alarms), GetPose, homing, MOVJ moves waited
for by queue index, the suction cup on and off as queued commands, an
unreachable target raising the limit alarm, and clearing it. The arm's
effector log must show the grasp and release where pydobotplus put them.

pydobotplus reads replies without a timeout, so a reply our arm never sends
would hang it: the whole check runs under a 120 s alarm.
"""

import os
import signal
import sys
import time

from cellrun import SimArm, scratch
from pydobotplus import Dobot
from pydobotplus.dobotplus import Alarm


def near(a, b, tol=1e-3):
    return all(abs(x - y) <= tol for x, y in zip(a, b))


def main() -> None:
    binary = sys.argv[1] if len(sys.argv) > 1 else "target/release/latentpick-cell"
    signal.alarm(120)
    with scratch("pydobotplus-") as work:
        arm = SimArm(binary, work, speedup=20)
        link = arm.link
        try:
            assert os.path.realpath(link) == arm.device, (link, arm.device)
            print(f"simulated Magician on {arm.device} (link {link})")

            d = Dobot(port=link)
            pose = d.get_pose()
            assert near(pose.position, (200.0, 0.0, 50.0, 0.0)), pose
            print(f"start-up and GetPose: {tuple(round(v, 1) for v in pose.position)}")

            d.wait_for_cmd(d.home())
            d.move_to(250.0, 0.0, -20.0, 0.0, wait=True)
            assert near(d.get_pose().position[:3], (250.0, 0.0, -20.0)), d.get_pose()
            d.wait_for_cmd(d.suck(True))
            d.move_to(200.0, 100.0, 0.0, 0.0, wait=True)
            d.wait_for_cmd(d.suck(False))
            print("home, MOVJ moves waited for by queue index, suction on and off: done")

            events = arm.events()
            assert [e["event"] for e in events] == ["grasp", "release"], events
            assert near(events[0]["at"], (250.0, 0.0, -20.0)) and near(events[1]["at"], (200.0, 100.0, 0.0)), events
            print(f"effector log: {events}")

            assert not d.get_alarms(), d.get_alarms()
            d.move_to(400.0, 0.0, 0.0, 0.0, wait=False)  # outside the 320 mm reach
            deadline = time.monotonic() + 10
            while Alarm.LIMIT_AXIS1_POS not in d.get_alarms():
                assert time.monotonic() < deadline, "no limit alarm for an unreachable target"
                time.sleep(0.05)
            d.clear_alarms()
            assert not d.get_alarms(), d.get_alarms()
            print("unreachable target: limit alarm raised, then cleared")
            d.close()
        finally:
            arm.close()
        assert arm.process.returncode == 0, f"sim-arm exited with {arm.process.returncode}"
        assert not os.path.lexists(link), "sim-arm removes its link on SIGTERM"
        print("pydobotplus check: passed")


if __name__ == "__main__":
    main()
