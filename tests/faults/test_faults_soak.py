"""Issue 8: the soak script, short: lockstep steps with recording on lose nothing.

scripts/soak.py runs for 20 s of stage time here (the full 10 minutes is run by hand and
reported in docs/faults.md); its JSON report must show every per-sample message of the
recorded span in the bag, no bag problems, a bag size near the prediction, every node
alive, and no memory growth beyond start-up noise.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow
SOAK = Path(__file__).resolve().parents[2] / "scripts" / "soak.py"


def test_short_soak_records_every_message_with_flat_memory(tmp_path):
    out = subprocess.run(
        # SIGINT first, so that soak.py stops its graph; SIGKILL only 30 s later
        ["timeout", "-s", "INT", "-k", "30", "400", sys.executable, str(SOAK),
         "--stage-seconds", "20",
         "--out", str(tmp_path), "--json"],
        capture_output=True, text=True, timeout=420, start_new_session=True,
        stdin=subprocess.DEVNULL)
    assert out.returncode == 0, out.stdout[-3000:] + out.stderr[-3000:]
    print(out.stdout)
    rep = json.loads(out.stdout.strip().splitlines()[-1])
    assert all(rep["alive"].values()), rep["alive"]
    bag = rep["bag"]
    assert not bag["problems"], bag["problems"]
    topics = bag["topics"].values()
    for topic, s in bag["topics"].items():
        assert s["missing_in_range"] == 0 and s["out_of_order"] == 0, (topic, s)
        every = 5 if topic == "/clock" else 1  # /clock: 1 kHz
        assert s["count"] == (s["last"] - s["first"]) // every + 1, (topic, s)
    # each topic is recorded from the moment the recorder discovered its publisher (a
    # few thousand samples apart at start-up) until the stop drained it; the span all four
    # share must be nearly the whole run, every sample of it in the bag
    common = min(s["last"] for s in topics) - max(s["first"] for s in topics) + 1
    assert common >= 20 / 2e-4 * 0.9, bag["topics"]
    assert 0.8 < rep["size_ratio"] < 1.25, rep["size_ratio"]
    for key, start in rep["rss_start_kb"].items():
        assert rep["rss_end_kb"][key] - start < 30 * 1024, (key, start, rep["rss_end_kb"])


def test_soak_clock_says_the_stage_is_silent_instead_of_waiting_without_end():
    # nothing publishes /clock on a private domain: the soak fails with the reason (it
    # once waited for /clock without end, until the test's timeout killed it)
    from graph_helpers import domain_id
    from nctf_bringup.stage_clock import StageClock

    with domain_id() as dom:
        clock = StageClock(dom, silence_s=0.3)
        try:
            with pytest.raises(TimeoutError,
                               match=r"no /clock for 0.3 s \(stage time never heard\)"):
                end = time.monotonic() + 30
                while time.monotonic() < end:
                    clock.poll(0.05)
        finally:
            clock.close()
