"""Short forms of the two stress scripts, run as a user runs them (their own processes,
their last line read): every service call answered while the stage runs and records
and clients die mid-call (scripts/stress_services.py), and every controller that
replaces a SIGKILLed one driving the stage (scripts/restart_cycles.py). The long forms
(2,000 calls and a crowd of 4 x 300, 100 cycles) are in docs/faults.md with their
figures; the crowd of four on one service is what lost answers at rclpy's default
service depth (5 of 3,302 in the long form).

The restart bound here is 10 s, not the long form's 3 s: the suite shares two cores
with itself, and a replacement's Python start-up alone took 1.0-1.5 s here under load.
What fails this test is a replacement that does not drive the stage at all (heard
nothing for a minute in earlier fault runs), not a slow one."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest
from graph_helpers import REPO, domain_id, ros_env

pytestmark = pytest.mark.slow


def run_script(name: str, *args: str, timeout_s: float) -> str:
    with domain_id() as domain:
        proc = subprocess.run(
            [sys.executable, str(REPO / "scripts" / name), "--domain", str(domain), *args],
            env=ros_env(domain=domain), capture_output=True, text=True, timeout=timeout_s,
            start_new_session=True)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    return out


def test_every_service_call_is_answered_while_the_stage_records_and_clients_die():
    out = run_script("stress_services.py", "--calls", "90", "--victim-every-s", "1",
                     "--crowd", "4", "--crowd-calls", "100", timeout_s=300)
    m = re.search(r"^stress_services: (\d+) calls, (\d+) answered, (\d+) lost, "
                  r"max latency (\d+\.\d\d) s$", out, re.M)
    assert m, out[-2000:]
    calls, answered, lost = (int(g) for g in m.groups()[:3])
    assert calls >= 490 and answered == calls and lost == 0, m.group(0)
    killed = int(re.search(r"(\d+) clients killed mid-call", out).group(1))
    assert killed >= 1, out[-2000:]


def test_every_controller_that_replaces_a_killed_one_drives_the_stage():
    out = run_script("restart_cycles.py", "--cycles", "5", "--within-s", "10",
                     "--drive-s", "0.5", timeout_s=300)
    m = re.search(r"^restart_cycles: (\d+) cycles, (\d+) heard within 10 s, "
                  r"max (\d+\.\d\d) s$", out, re.M)
    assert m, out[-2000:]
    assert m.group(1) == m.group(2) == "5", m.group(0)
