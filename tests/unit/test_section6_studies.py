"""Issue 7: the paper's Section 6 studies (Figs. 17-21) as an offline batch.

One run of `scripts/section6_studies.py --quick --workers 2` (about 10 s: two objects per
case, omega_n*T in {0.02, 0.25}, all of Fig. 19's margins) feeds every test through the
results.json it writes; each test checks a claim of the paper or a property the emulation
must have for the comparison to mean anything.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import pytest
from ballscrew_sim.params import StageParams
from nctf_controller.studies import StudyConfig, StudyObject, design_object

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("section6")
    proc = subprocess.run(
        [sys.executable, str(ROOT / "scripts/section6_studies.py"), "--quick", "--workers", "2",
         "--out", str(out)],
        capture_output=True, text=True, timeout=300, check=False,
    )
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out, json.loads((out / "results.json").read_text()), proc


def _objects(data, case):
    return [o for o in data["objects"] if o["object"]["case"] == case]


def _finite(v) -> bool:
    return isinstance(v, float) and math.isfinite(v)


def test_cli_writes_results_figures_and_a_finished_progress_bar(run):
    out, data, proc = run
    for name in ("fig18_case1.png", "fig20_case2.png", "fig21_case3.png",
                 "fig19_margins.png"):
        assert (out / name).stat().st_size > 10_000, name
    total = 6 + 6 * 2 + len(StudyConfig().fig19_margins)
    last = proc.stderr.strip().splitlines()[-1]
    assert f"{total}/{total}" in last and "ETA" in last
    assert "| 1 | all |" in proc.stdout and "| 3 | all |" in proc.stdout
    assert data["workers"] == 2


def test_mean_gaps_are_finite_and_below_the_30_percent_margin_rule(run):
    # The paper's rule is zeta_prac less a margin of at least 30 %: a mean gap beyond
    # that would make the rule unsafe on average (paper: 10 %, 16 %, 6 %).
    _, data, _ = run
    rows = {r["case"]: r for r in data["summary"] if r["object"] == "all"}
    assert set(rows) == {1, 2, 3}
    for case, r in rows.items():
        assert _finite(r["mean_gap"]), case
        assert 0.0 <= r["mean_gap"] < 0.30, (case, r["mean_gap"])
        assert r["n_points"] - r["n_no_limit"] >= 3


def test_case1_simulated_kpu_and_limits_match_the_linear_objects_exact_analysis(run):
    # The object is linear and the NCT a straight line, so the P-only ultimate gain and
    # the NCTF limit found by simulation must equal the sampled-data analysis of that
    # same loop (design.linear_kpu / linear_zeta_limit): a check of the searches and
    # of the oscillation detector, which the friction cases cannot have.
    _, data, _ = run
    objs = _objects(data, 1)
    assert [o["object"]["value"] for o in objs] == [0.001, 750.0]
    for o in objs:
        assert o["alpha"] == 505.0 and o["K"] == pytest.approx(32.3e-3)
        assert o["kpu"] == pytest.approx(o["kpu_linear_exact"], rel=0.03)
        for p in o["points"]:
            assert _finite(p["zeta_limit"])
            assert p["zeta_limit"] == pytest.approx(p["zeta_linear_exact"], rel=0.05)


def test_friction_makes_the_nctf_limit_far_exceed_the_linear_limit(run):
    # Section 4: the linear (macro-model, Jury) limit is far too conservative because
    # Coulomb friction stabilises the loop.
    _, data, _ = run
    objs = [o for o in _objects(data, 2) if o["object"]["value"] > 0] + _objects(data, 3)
    assert len(objs) == 3
    checked = 0
    for o in objs:
        for p in o["points"]:
            assert _finite(p["zeta_limit"]), (o["object"]["name"], p["omega_n_T"])
            if _finite(p["zeta_linear_macro"]):
                assert p["zeta_limit"] > 2.0 * p["zeta_linear_macro"]
                checked += 1
    assert checked >= 5


def test_case2_without_coulomb_friction_identifies_the_viscous_macro_model(run):
    # Tfmax = 0: the open-loop run decays viscously, so the NCT line has the slope
    # Csd / (J + M r^2) and Eq. 2 gives K = Km r / Csd.
    _, data, _ = run
    (o,) = [o for o in _objects(data, 2) if o["object"]["value"] == 0.0]
    p = StageParams()
    r = p.screw_ratio_m_per_rad
    assert o["alpha"] == pytest.approx(
        p.viscous_nms_per_rad / (p.inertia_kgm2 + p.table_mass_kg * r * r), rel=0.02)
    assert o["K"] == pytest.approx(p.km_nm_per_a * r / p.viscous_nms_per_rad, rel=0.01)


def test_case3_nct_has_the_requested_inclination_and_kpu_falls_as_it_grows(run):
    _, data, _ = run
    objs = _objects(data, 3)
    for o in objs:
        assert o["alpha"] == pytest.approx(o["object"]["value"], rel=1e-3)
    assert len({o["K"] for o in objs}) == 1  # one open-loop run, one K
    kpus = [o["kpu"] for o in sorted(objs, key=lambda o: o["alpha"])]
    assert kpus == sorted(kpus, reverse=True)


def test_fig19_zero_margin_oscillates_while_30_percent_and_more_are_good(run):
    _, data, _ = run
    resp = {r["margin"]: r for r in data["fig19"]["responses"]}
    r0, r60 = resp[0.0], resp[0.6]
    assert r0["sustained"] or r0["settling_time_s"] is None
    assert r0["overshoot"] > 10.0 * r60["overshoot"]
    assert not r0["good"] and r60["good"]
    assert data["fig19"]["good_from_margin"] is not None
    assert data["fig19"]["good_from_margin"] <= 0.3  # the paper's rule suffices here


def test_results_do_not_depend_on_the_process_that_computed_them(run):
    # Fixed seeds and a fresh plant per task: this process reproduces a worker's KPu.
    _, data, _ = run
    (o,) = [o for o in _objects(data, 1) if o["object"]["value"] == 750.0]
    cfg = StudyConfig().quick()
    d = design_object(StudyObject(1, 750.0, cfg.omega_n_T), cfg)
    assert d.kpu == o["kpu"] and d.kpu_trials == o["kpu_trials"]
