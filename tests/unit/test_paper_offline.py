"""Issue 4: the paper's design procedure on the calibrated plant, in-process.

One full run of nctf_controller.procedure (about 10 s here) feeds every test; each test
checks one of the paper's claims against the tolerance the issue sets.
"""

from __future__ import annotations

import math

import pytest
from ballscrew_sim.plant import BallscrewPlant
from nctf_controller.in_process_stage import InProcessStage
from nctf_controller.paper_table import fig9_mean_gap, summarise
from nctf_controller.procedure import ProcedureConfig, run_procedure


class WarmthLoggingStage(InProcessStage):
    """Notes the plant's warm-up state (0 cold, 1 warm) at the start of every run, and the
    tag each run was observed under."""

    def __init__(self, plant: BallscrewPlant) -> None:
        super().__init__(plant)
        self.runs: list[tuple[float, str]] = []  # (warmth at the start, tag)

    def run(self, setup, reference_m):
        self.runs.append((self.plant.warmth, ""))
        return super().run(setup, reference_m)

    def observe(self, kind, params, record, result):
        self.runs[-1] = (self.runs[-1][0], params.get("tag") or kind)


@pytest.fixture(scope="module")
def stage():
    s = WarmthLoggingStage(BallscrewPlant(seed=1))
    s.res = run_procedure(s, ProcedureConfig())
    return s


@pytest.fixture(scope="module")
def res(stage):
    return stage.res


def test_the_runs_compared_for_warmth_start_from_the_cold_stage(stage):
    """Both Fig. 13 runs and the "cold" staircase run on Table 1 friction; the warm
    staircase on a stage the warm-up took most of the way (physics.md: 1 - exp(-E/300 J))."""
    warmth = {tag: w for w, tag in stage.runs}
    assert warmth["fig13:without"] == warmth["fig13:with"] == warmth["fig16:cold"] == 0.0
    assert warmth["fig16:warm"] > 0.9
    # the runs before warm the stage (so the cold start is the procedure's doing)
    assert warmth["fig11:C"] > 0.1


def test_open_loop_identifies_alpha_and_K_near_paper(res):
    assert res.open_loop.alpha == pytest.approx(505.0, rel=0.25)
    assert pytest.approx(32.3, rel=0.25) == res.open_loop.K * 1e3


def test_ultimate_gain_search_finds_paper_kpu_with_1um_step(res):
    assert res.ultimate.kpu / 1e3 == pytest.approx(2.4, rel=0.25)
    # bracketed: a stable gain within the search tolerance below it
    assert res.ultimate.kp_stable < res.ultimate.kpu <= 1.02 * res.ultimate.kp_stable + 1e-9


def test_fig9_nctf_limits_lie_near_zeta_prac_and_above_linear_limit(res):
    assert len(res.fig9) >= 5
    assert fig9_mean_gap(summarise(res).fig9) <= 0.20
    for p, lin in zip(res.fig9, res.fig9_linear, strict=True):
        assert math.isfinite(p.zeta_limit)
        if math.isfinite(lin):
            assert p.zeta_limit > 2.0 * lin


def test_fig11_10nm_step_resolution_improves_from_A_to_C(res):
    m = [res.fig11[n].metrics for n in "ABC"]
    assert [c.omega_n_T for c in res.compensators] == sorted(c.omega_n_T for c in res.compensators)
    assert m[0].rise_time_s > m[1].rise_time_s > m[2].rise_time_s
    assert abs(m[2].steady_state_error_m) <= abs(m[0].steady_state_error_m)


def test_fig13_antiwindup_removes_the_overshoot_of_a_20mm_step(res):
    no_aw, aw = res.fig13["without"].metrics, res.fig13["with"].metrics
    assert no_aw.overshoot > 0.02  # "several percent" (paper 9.3%)
    assert aw.overshoot < 1e-4  # paper: under 0.01%
    assert res.fig13["with"].record.frozen.any()
    assert not res.fig13["without"].record.frozen.any()


@pytest.mark.parametrize("height", ProcedureConfig().step_heights_m)
def test_fig15_every_step_height_settles_within_10nm(res, height):
    m = res.fig15[height].metrics
    assert m.settling_time_s is not None
    assert abs(m.steady_state_error_m) < 10e-9
    assert m.steady_state_ptp_m < 10e-9


def test_fig16_5nm_staircase_resolved_cold_and_warm_with_the_same_controller(res):
    assert all(res.fig16_cold.resolution.resolved)
    assert all(res.fig16_warm.resolution.resolved)
    assert res.warmth_after_warm_up > 0.9


def test_fig13_with_antiwindup_the_current_saturates_only_while_reaching(res):
    """Paper: "the antiwindup better utilizes the driving force, saturating only during
    the reaching phase". Without it the wound-up integral drives the stage at the limit
    on every swing about the target."""
    aw, no_aw = res.fig13["with"], res.fig13["without"]
    assert aw.metrics.limit_after_arrival_s == 0.0
    # the reaching phase does saturate (from sample 2: the computation delay)
    assert aw.record.saturated[2:100].all()
    assert no_aw.metrics.limit_after_arrival_s > 0.2  # s: most of the 0.7 s of swings


@pytest.mark.xfail(strict=True, reason=(
    "not reproduced: without antiwindup braking winds the integrator the other way (KI*I "
    "about -390 A at the first stop) and the error swings by mm for 0.7 s before it first "
    "enters +/-10 nm (about 0.9 s against 0.5 s); the paper reports no change; "
    "scripts/fig13_study.py (--trace) shows why and the ratio growing with the overshoot"))
def test_fig13_time_to_reach_10nm_is_about_unchanged_by_the_antiwindup(res):
    ta = res.fig13["without"].metrics.reach_time_s
    tb = res.fig13["with"].metrics.reach_time_s
    assert ta is not None and tb is not None
    assert abs(ta - tb) <= 0.2 * tb


def test_paper_table_meets_every_claim_but_the_fig13_timing(res):
    from nctf_controller.paper_table import paper_table

    rows = paper_table(summarise(res))
    assert len(rows) == 18
    assert [r.quantity for r in rows if not r.meets] == [
        "Fig. 13 time to reach +/-10 nm without/with [ms]"]
