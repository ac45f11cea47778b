"""Issue 7: the main job's pipeline, shortened by --quick (same code path), end to end.

Graph up in lockstep, full tuning recorded to a bag, graph down, paper table computed
from the bag, figures, Section 6 batch, report. The report's table must meet the paper's
claims except the one documented as not reproduced (Fig. 13 timing).
"""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.slow
ROOT = Path(__file__).resolve().parents[2]
NOT_REPRODUCED = {"Fig. 13 time to reach +/-10 nm without/with [ms]"}


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    p = subprocess.run([sys.executable, str(ROOT / "scripts/reproduce_paper.py"), "--quick",
                        "--out", str(out)], capture_output=True, text=True, timeout=1200)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    return out, p.stdout


def table_rows(md: str) -> dict[str, tuple[str, str]]:
    rows = {}
    for line in md.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split(" | ")]
        if len(cells) == 5 and cells[4] in ("yes", "NO"):
            rows[cells[0]] = (cells[2], cells[4])
    return rows


def test_report_meets_the_papers_claims_but_the_documented_one(report):
    out, _ = report
    rows = table_rows((out / "report.md").read_text())
    assert {"alpha [1/s]", "K [mm/(A s)]", "KPu [A s/mm] (1 um step)",
            "Fig. 9 mean gap NCTF limit vs zeta_prac",
            "Fig. 13 overshoot without antiwindup", "Fig. 13 overshoot with antiwindup",
            "Fig. 16 5 nm staircase, cold", "Fig. 16 5 nm staircase, warm"} <= set(rows)
    assert sum(k.startswith("Fig. 15 step") for k in rows) == 3
    failing = {k for k, (_, meets) in rows.items() if meets == "NO"}
    assert failing == NOT_REPRODUCED
    kpu = float(rows["KPu [A s/mm] (1 um step)"][0])
    assert 1.8 <= kpu <= 3.0


def test_report_has_figures_html_bag_and_timing(report):
    out, stdout = report
    assert (out / "report.html").stat().st_size > 1000
    assert any((out / "figures").glob("step_*.png"))
    assert (out / "figures" / "phase_plane.png").exists()
    assert any((out / "section6").glob("*.png"))
    # the Section 6 sweep's results file and its gap figure (nctf_bringup.sweeps)
    assert (out / "section6" / "section6.sweep.yaml").stat().st_size > 1000
    assert (out / "section6" / "section6_gaps.png").exists()
    assert any((out / "bags").glob("*/metadata.yaml"))
    assert re.search(r"done in \d+ s", stdout)


def test_the_bag_holds_exactly_the_in_process_procedures_results(report):
    """Lockstep through four processes and DDS, recorded and read back: every metric equal
    to the in-process run of the same procedure and seed (scripts/paper_offline.py)."""
    out, _ = report
    bag = next((out / "bags").glob("*run_full_tuning"))
    p = subprocess.run([sys.executable, str(ROOT / "scripts/paper_offline.py"), "--quick",
                        "--compare-bag", str(bag)], capture_output=True, text=True,
                       timeout=600)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    assert "every result equal" in p.stdout
