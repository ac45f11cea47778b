"""The tuner's replies, without ROS: each experiment's results written into its service
response (curves as lists, SI units but where the .srv names another), the one-line
message, and the result dict the tuner saves as YAML (to_yaml). Responses are written by
field name (any object with the .srv's fields will do)."""

from __future__ import annotations

from dataclasses import asdict
from typing import Any

import numpy as np
import yaml

from . import experiments as ex
from .design import Compensator, zeta_prac
from .paper_table import paper_table, summarise
from .procedure import ProcedureResults


def _plain(obj: Any) -> Any:
    """YAML-safe copy: numpy scalars/arrays to Python, tuples to lists."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def to_yaml(obj: Any) -> str:
    """A result as the YAML the tuner saves, logs and marks in the bag (key order kept)."""
    return yaml.safe_dump(_plain(obj), sort_keys=False)


ZETA_PRAC_CURVE_OMEGA_N_T = (0.01, 0.5, 30)
"""find_ultimate_gain's zeta_prac curve (Eq. 5): omega_n T from, to, points (geometric)."""


def open_loop(res: Any, ol: ex.OpenLoopResult, current_a: float, duration_s: float) -> dict:
    r = ol.record
    res.final_displacement_m, res.k_m_per_a_s, res.alpha_per_s = ol.build.xf, ol.K, ol.alpha
    res.max_velocity_m_s = float(np.max(np.abs(ol.velocity_m_s)))
    res.time_s, res.position_m = r.t_s.tolist(), (r.laser_m - r.laser_m[0]).tolist()
    res.velocity_m_s, res.current_a_curve = ol.velocity_m_s.tolist(), r.current_a.tolist()
    res.nct_error_m = ol.nct.e_knots.tolist()
    res.nct_error_rate_m_s = ol.nct.rate_knots.tolist()
    res.message = f"alpha {ol.alpha:.1f} 1/s, K {ol.K * 1e3:.2f} mm/(A s)"
    return {"alpha_per_s": ol.alpha, "k_m_per_a_s": ol.K, "xf_m": ol.build.xf,
            "ur_a": current_a, "tr_s": duration_s, "nct": ol.nct.to_dict()}


def ultimate_gain(res: Any, ug: ex.UltimateGainResult, step_m: float, alpha: float,
                  K: float, sample_period_s: float) -> dict:
    res.kpu_a_s_per_mm, res.step_m = ug.kpu / 1e3, step_m
    res.trial_kp_a_s_per_mm = [t.kp / 1e3 for t in ug.trials]
    res.trial_oscillated = [t.verdict.sustained for t in ug.trials]
    res.trial_amplitude_m = [t.verdict.amplitude_m for t in ug.trials]
    lo, hi, n = ZETA_PRAC_CURVE_OMEGA_N_T
    wn = np.geomspace(lo / sample_period_s, hi / sample_period_s, n)
    res.omega_n_rad_s = wn.tolist()
    res.zeta_prac = [zeta_prac(w, ug.kpu, alpha, K) for w in wn]  # Eq. 5
    res.message = f"KPu {ug.kpu / 1e3:.3f} A s/mm with a {step_m * 1e6:g} um step"
    return {"kpu_a_s_per_m": ug.kpu, "kp_stable_a_s_per_m": ug.kp_stable, "step_m": step_m,
            "trials": [{"kp": t.kp, **asdict(t.verdict)} for t in ug.trials]}


def design(res: Any, comps: list[Compensator], kpu: float, alpha: float, K: float,
           margin: float) -> dict:
    res.names, res.omega_n_t = [c.name for c in comps], [c.omega_n_T for c in comps]
    res.omega_n_rad_s = [c.omega_n for c in comps]
    res.zeta_prac = [zeta_prac(c.omega_n, kpu, alpha, K) for c in comps]
    res.zeta, res.kp_a_s_per_m = [c.zeta for c in comps], [c.kp for c in comps]
    res.ki_a_per_m = [c.ki for c in comps]
    return {"compensators": [asdict(c) for c in comps], "margin": margin}


def stability_limit(res: Any, omega_n_t: list[float], points: list[ex.StabilityLimitPoint],
                    zeta_pracs: list[float]) -> dict:
    gaps = [(p.zeta_limit - z) / z for p, z in zip(points, zeta_pracs, strict=True)]
    res.omega_n_t, res.zeta_limit = omega_n_t, [p.zeta_limit for p in points]
    res.zeta_prac, res.gap = zeta_pracs, gaps
    res.mean_gap = float(np.mean(np.abs(gaps)))
    res.message = f"mean gap {res.mean_gap * 100:.1f}%"
    return {"points": [asdict(p) for p in points], "zeta_prac": zeta_pracs,
            "mean_gap": res.mean_gap}


def step(res: Any, r: ex.StepResult, start_m: float, target_m: float,
         antiwindup: bool) -> dict:
    m, rec = r.metrics, r.record
    res.overshoot_ratio, res.rise_time_s = m.overshoot, m.rise_time_s or -1.0
    res.settling_time_s = -1.0 if m.settling_time_s is None else m.settling_time_s
    res.final_error_m = m.final_error_m
    res.max_abs_current_a = float(np.max(np.abs(rec.current_a)))
    res.saturated_fraction = float(np.mean(rec.saturated))
    res.time_s, res.reference_m = rec.t_s.tolist(), rec.reference_m.tolist()
    res.position_m, res.current_a = rec.laser_m.tolist(), rec.current_a.tolist()
    res.message = (f"step {(target_m - start_m) * 1e3:.6g} mm, antiwindup "
                   f"{'on' if antiwindup else 'off'}: overshoot {m.overshoot * 100:.4f}%, "
                   f"steady error {m.steady_state_error_m * 1e9:.2f} nm")
    return {"height_m": target_m - start_m, "start_m": start_m, **asdict(m)}


def staircase(res: Any, sc: ex.StaircaseRun, step_m: float) -> dict:
    rr = sc.resolution
    res.resolved = all(rr.resolved)
    res.level_reference_m, res.level_mean_m = sc.levels_m.tolist(), list(rr.means_m)
    res.level_std_m = list(rr.stds_m)
    res.time_s, res.reference_m = sc.record.t_s.tolist(), sc.record.reference_m.tolist()
    res.position_m = sc.record.laser_m.tolist()
    res.message = f"{sum(rr.resolved)}/{len(rr.resolved)} steps of {step_m * 1e9:g} nm resolved"
    return {"step_m": step_m, **asdict(rr)}


def warm_up(res: Any, rec: Any, curve_rate_hz: float, sample_period_s: float) -> dict:
    res.max_abs_error_m = float(np.max(np.abs(rec.error_m)))
    res.rms_current_a = float(np.sqrt(np.mean(rec.current_a ** 2)))
    if curve_rate_hz > 0:
        every = max(1, round(1.0 / (curve_rate_hz * sample_period_s)))
        res.time_s, res.reference_m = rec.t_s[::every].tolist(), rec.reference_m[::every].tolist()
        res.position_m = rec.laser_m[::every].tolist()
    return {"max_abs_error_m": res.max_abs_error_m, "rms_current_a": res.rms_current_a}


def full_tuning(res: Any, result: ProcedureResults) -> dict:
    """Fills the reply, report_yaml being the returned summary as YAML."""
    ol, comps = result.open_loop, result.compensators
    res.alpha_per_s, res.k_m_per_a_s = ol.alpha, ol.K
    res.kpu_a_s_per_mm = result.ultimate.kpu / 1e3
    res.chosen_compensator = comps[-1].name
    res.kp_a_s_per_m, res.ki_a_per_m = comps[-1].kp, comps[-1].ki
    res.step_heights_m = list(result.fig15)
    res.step_final_error_m = [r.metrics.final_error_m for r in result.fig15.values()]
    res.step_settling_time_s = [-1.0 if r.metrics.settling_time_s is None
                                else r.metrics.settling_time_s for r in result.fig15.values()]
    table = [asdict(r) for r in paper_table(summarise(result))]
    res.message = (f"alpha {ol.alpha:.1f} 1/s, K {ol.K * 1e3:.2f} mm/(A s), KPu "
                   f"{res.kpu_a_s_per_mm:.3f} A s/mm; {comps[-1].name} applied; "
                   f"{sum(r['meets'] for r in table)}/{len(table)} paper claims met")
    summary = {"alpha_per_s": ol.alpha, "k_m_per_a_s": ol.K,
               "kpu_a_s_per_m": result.ultimate.kpu, "compensators": [asdict(c) for c in comps],
               "paper_table": table, "nct": ol.nct.to_dict()}
    res.report_yaml = to_yaml(summary)
    return summary
