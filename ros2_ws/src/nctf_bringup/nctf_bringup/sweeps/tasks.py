"""What a sweep computes: its tasks, each a call of a pure core function (no ROS).

A ``Sweep`` is a named list of ``Task``s. A task names the core function and its
arguments, carries its parameters as plain data (what the results file and a failure
report show) and a digest of everything its result depends on, so that a stored result
is reused on resume only when it was computed from the same inputs. A task may need the
result of one other task (a limit point needs its object's design): the runner passes
that result as the first argument.

Sweeps defined here (docs/sweeps.md):

- ``section6_sweep``: the paper's Section 6, Cases 1-3 and Fig. 19 (``studies``).
- ``fig9_sweep``: the Fig. 9 stability limits of the Table 1 stage (cold, friction held),
  its design and the NCTF limit at each of Fig. 9's omega_n*T, with the Section 6 searches.
- ``antiwindup_sweep`` with ``FIG13_CASES`` or ``FIG13_GRID``: the procedure up to Fig. 13
  with one thing changed per point (``antiwindup_point``).
- ``grid_sweep``: a user grid over stage (friction) and compensator parameters from a
  YAML mapping, as a stability map (``study: stability_map``) or antiwindup points
  (``study: antiwindup``).
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Any

from ballscrew_sim.params import StageParams, flat_params, from_flat
from ballscrew_sim.plant import BallscrewPlant
from nctf_controller import studies
from nctf_controller.in_process_stage import InProcessStage
from nctf_controller.procedure import ProcedureConfig, run_procedure
from nctf_controller.studies import StudyConfig, StudyObject

FORMAT = "nctf-sweep/1"
"""Version of the task digests and of the results file; bump when a task's meaning changes."""


@dataclass(frozen=True)
class Task:
    """One unit of work: ``fn(*args)``, or ``fn(result of needs, *args)``.

    Attributes
    ----------
    key : str
        Unique in its sweep and stable across runs (the resume key), e.g.
        ``"limit case=2 value=0.046 omega_n_T=0.1"``.
    kind : str
        "design", "limit", "margin" or "antiwindup": how the result is decoded.
    fn : callable
        A module-level pure function (workers import it by name).
    args : tuple
        Picklable arguments after the needed result.
    params : dict
        Plain data describing the point (SI units).
    digest : str
        Hash of ``FORMAT``, kind, params and every input the result depends on.
    needs : str or None
        Key of the task whose result is passed first.
    priority : int
        Higher starts earlier among ready tasks (long designs first).
    """

    key: str
    kind: str
    fn: Callable[..., Any] = field(repr=False)
    args: tuple = field(repr=False)
    params: dict[str, Any]
    digest: str
    needs: str | None = None
    priority: int = 0


@dataclass(frozen=True)
class Sweep:
    """A named list of tasks; ``meta`` is plain data for the results file's header."""

    name: str
    study: str
    """"stability" (designs, limit points, margins) or "antiwindup"."""
    tasks: tuple[Task, ...]
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        keys = [t.key for t in self.tasks]
        if len(set(keys)) != len(keys):
            raise ValueError(f"sweep {self.name!r}: task keys are not unique")
        known = set(keys)
        for t in self.tasks:
            if t.needs is not None and t.needs not in known:
                raise ValueError(f"task {t.key!r} needs {t.needs!r}, which is not in the sweep")


def plain(v: Any) -> Any:
    """Plain JSON-able data: tuples as lists, numpy scalars as Python numbers, and
    non-finite floats as the strings "nan", "inf", "-inf" (JSON has none of them)."""
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return v
    if isinstance(v, int) and not isinstance(v, bool):
        return int(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return float(v)
    if isinstance(v, Mapping):
        return {str(k): plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [plain(x) for x in v]
    if hasattr(v, "item"):  # numpy scalar
        return plain(v.item())
    raise TypeError(f"not plain data: {type(v).__name__}")


def unplain(v: Any) -> Any:
    """Inverse of ``plain`` for the non-finite floats (lists stay lists)."""
    if isinstance(v, str):
        return {"nan": math.nan, "inf": math.inf, "-inf": -math.inf}.get(v, v)
    if isinstance(v, dict):
        return {k: unplain(x) for k, x in v.items()}
    if isinstance(v, list):
        return [unplain(x) for x in v]
    return v


def _digest(kind: str, params: Mapping[str, Any], inputs: Any) -> str:
    blob = json.dumps(plain([FORMAT, kind, params, inputs]), sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


def _num(v: float) -> str:
    return repr(float(v))


# -- stability studies (Section 6, Fig. 9, user maps) ------------------------------------
_GRID_FIELDS = {"case1_alpha_obj", "case2_tfmax_nm", "case3_alpha_c", "omega_n_T",
                "nominal_omega_n_T", "fig19_alpha_obj", "fig19_margins"}


def _cfg_inputs(cfg: StudyConfig) -> dict[str, Any]:
    """The StudyConfig fields a single task depends on (not the grids), so that a wider
    grid reuses the points already stored."""
    return {k: v for k, v in asdict(cfg).items() if k not in _GRID_FIELDS}


def _object_params(obj: StudyObject, seed: int) -> dict[str, Any]:
    return {"case": obj.case, "value": obj.value, "stage": dict(obj.stage), "seed": seed,
            "object": obj.name}


def _object_key(obj: StudyObject, seed: int) -> str:
    extra = "".join(f" {k}={_num(v)}" for k, v in obj.stage)
    return f"case={obj.case} value={_num(obj.value)}{extra} seed={seed}"


def stability_tasks(
    items: Sequence[tuple[StudyObject, StudyConfig]],
    margins: Mapping[int, Sequence[float]] | None = None,
) -> list[Task]:
    """Design, limit-point and margin tasks for each (object, config) pair.

    ``margins`` maps an index into ``items`` to the Fig. 19 margins run on that object
    (at its config's ``fig19_omega_n_T``). Ballscrew designs get the highest priority:
    they are the longest tasks and everything else of their object waits for them.
    """
    tasks: list[Task] = []
    margins = margins or {}
    for i, (obj, cfg) in enumerate(items):
        base = _object_params(obj, cfg.seed)
        okey = _object_key(obj, cfg.seed)
        cfg_d = _cfg_inputs(cfg)
        dkey = f"design {okey}"
        tasks.append(Task(dkey, "design", studies.design_object, (obj, cfg), base,
                          _digest("design", base, cfg_d), None, 2 if obj.case != 1 else 1))
        for wt in obj.omega_n_T:
            p = {**base, "omega_n_T": wt}
            tasks.append(Task(f"limit {okey} omega_n_T={_num(wt)}", "limit",
                              studies.limit_point, (wt, cfg), p, _digest("limit", p, cfg_d),
                              dkey))
        for m in margins.get(i, ()):
            p = {**base, "margin": m, "omega_n_T": cfg.fig19_omega_n_T}
            tasks.append(Task(f"margin {okey} margin={_num(m)}", "margin",
                              studies.margin_response, (m, cfg), p,
                              _digest("margin", p, cfg_d), dkey))
    return tasks


def section6_sweep(cfg: StudyConfig | None = None) -> Sweep:
    """The paper's Section 6: Cases 1-3 on their grids and Fig. 19's margins."""
    cfg = cfg or StudyConfig()
    objects = studies.study_objects(cfg)
    idx = next((i for i, o in enumerate(objects)
                if o.case == 1 and o.value == cfg.fig19_alpha_obj), None)
    if idx is None:
        raise ValueError(f"fig19_alpha_obj {cfg.fig19_alpha_obj} must be one of "
                         f"case1_alpha_obj {cfg.case1_alpha_obj}")
    tasks = stability_tasks([(o, cfg) for o in objects], {idx: cfg.fig19_margins})
    return Sweep("section6", "stability", tuple(tasks),
                 {"config": asdict(cfg), "fig19_object": _object_key(objects[idx], cfg.seed)})


def fig9_sweep(cfg: StudyConfig | None = None,
               omega_n_T: Sequence[float] | None = None) -> Sweep:
    """Fig. 9: the Table 1 stage (Tfmax 0.046 N m, friction held cold), its NCTF limit at
    each of Fig. 9's omega_n*T (default: the procedure's seven) against zeta_prac and
    the linear limit."""
    cfg = cfg or StudyConfig()
    omega_n_T = ProcedureConfig().fig9_omega_n_T if omega_n_T is None else omega_n_T
    obj = StudyObject(2, StageParams().friction.coulomb_nm, tuple(omega_n_T))
    return Sweep("fig9", "stability", tuple(stability_tasks([(obj, cfg)])),
                 {"config": asdict(cfg)})


# -- antiwindup points (Fig. 13) ----------------------------------------------------------
FIG13_BASE = replace(ProcedureConfig(), stability_check=False, resolution=False,
                     step_heights_m=())
"""The procedure up to Fig. 13 (no Fig. 9 check, no Fig. 15 series, no staircases)."""


@dataclass(frozen=True)
class AntiwindupPoint:
    """The 20 mm step of Fig. 13 without and with antiwindup, for one procedure set-up.

    Attributes
    ----------
    overshoot_without, overshoot_with : float
        Fraction of the step.
    reach_without_s, reach_with_s : float or None
        Time to first enter +/-10 nm (s); None if never.
    nct_rate_max_m_s : float
        The NCT's top rate (m/s): how close to the stage's top speed it runs.
    alpha, K, kpu : float
        1/s, m/(A s), A s/m from the procedure's open loop and P-only test.
    kp, ki : float
        Compensator C's gains (A s/m, A/m).
    """

    overshoot_without: float
    reach_without_s: float | None
    overshoot_with: float
    reach_with_s: float | None
    nct_rate_max_m_s: float
    alpha: float
    K: float
    kpu: float
    kp: float
    ki: float

    @property
    def reach_ratio(self) -> float:
        """Time to reach without / with antiwindup; inf if it never reaches without."""
        if self.reach_without_s is None or not self.reach_with_s:
            return math.inf
        return self.reach_without_s / self.reach_with_s


_PROC_FIELDS = {f.name for f in fields(ProcedureConfig)}


def procedure_config(changes: Mapping[str, Any]) -> ProcedureConfig:
    """``FIG13_BASE`` with changes by field name; ``compensator_C_omega_n_T`` sets C's
    omega_n*T (A and B keep 0.02 and 0.1)."""
    changes = dict(changes)
    if "compensator_C_omega_n_T" in changes:
        a, b, _ = FIG13_BASE.compensators_omega_n_T
        changes["compensators_omega_n_T"] = (a, b, float(changes.pop("compensator_C_omega_n_T")))
    unknown = set(changes) - _PROC_FIELDS
    if unknown:
        raise ValueError(f"unknown procedure parameter(s) {sorted(unknown)}; known: "
                         f"compensator_C_omega_n_T, {', '.join(sorted(_PROC_FIELDS))}")
    changes = {k: tuple(v) if isinstance(v, list) else v for k, v in changes.items()}
    return replace(FIG13_BASE, **changes)


def antiwindup_point(procedure: dict[str, Any], stage: dict[str, float],
                     seed: int) -> AntiwindupPoint:
    """The procedure up to Fig. 13 on a fresh plant (warming as it runs, as the main
    job's), with procedure and stage (flat names, SI) changes."""
    plant = BallscrewPlant(params=from_flat(stage), seed=seed)
    res = run_procedure(InProcessStage(plant), procedure_config(procedure))
    no_aw, aw = res.fig13["without"].metrics, res.fig13["with"].metrics
    c = res.compensators[-1]
    return AntiwindupPoint(no_aw.overshoot, no_aw.reach_time_s, aw.overshoot, aw.reach_time_s,
                           float(res.open_loop.nct.rate_knots[-1]), res.open_loop.alpha,
                           res.open_loop.K, res.ultimate.kpu, c.kp, c.ki)


def _label_num(v: Any) -> str:
    return f"{v:g}" if isinstance(v, float) else str(v)


def antiwindup_tasks(points: Sequence[tuple[str, dict[str, Any], dict[str, float]]],
                     seed: int = 1) -> list[Task]:
    """One task per (label, procedure changes, stage changes)."""
    out = []
    for label, proc, stage in points:
        p = {"label": label, "procedure": dict(proc), "stage": dict(stage), "seed": seed}
        inputs = {"base": asdict(FIG13_BASE), "stage_params": flat_params(from_flat(stage))}
        out.append(Task(f"antiwindup {label} seed={seed}", "antiwindup", antiwindup_point,
                        (dict(proc), dict(stage), seed), p, _digest("antiwindup", p, inputs)))
    return out


_P0 = StageParams()
FIG13_CASES: list[tuple[str, dict[str, Any], dict[str, float]]] = [
    *[(f"C at omega_n T {wt}", {"compensator_C_omega_n_T": wt}, {})
      for wt in (0.1, 0.2, 0.25, 0.27, 0.28, 0.3, 0.33)],
    *[(f"open loop {i:.0f} A for {t * 1e3:.0f} ms",
       {"open_loop_current_a": i, "open_loop_duration_s": t}, {})
      for i, t in ((2.0, 0.12), (4.0, 0.2), (6.0, 0.1))],
    *[(f"winding {r:.0f} ohm", {}, {"winding_resistance_ohm": r}) for r in (1.0, 4.0)],
    *[(f"viscous Csd x{m:g}", {}, {"viscous_nms_per_rad": _P0.viscous_nms_per_rad * m})
      for m in (2.0, 3.0)],
    *[(f"Coulomb Tc x{m:g}", {}, {"friction.coulomb_nm": _P0.friction.coulomb_nm * m})
      for m in (0.5, 2.0)],
]
"""One thing changed per point; the defaults are C at 0.3, 6 A for 200 ms, 2 ohm."""

FIG13_GRID: list[tuple[str, dict[str, Any], dict[str, float]]] = [
    (f"{i:.0f} A {t * 1e3:.0f} ms, C at {wt}",
     {"open_loop_current_a": i, "open_loop_duration_s": t, "compensator_C_omega_n_T": wt}, {})
    for i, t in ((1.0, 0.38), (2.0, 0.12), (2.0, 0.2), (3.0, 0.2), (4.0, 0.2), (6.0, 0.2))
    for wt in (0.25, 0.27, 0.3, 0.33, 0.36, 0.4)
]
"""The open-loop run behind the NCT against compensator C's omega_n T (1 A for 380 ms and
2 A for 120 ms give the paper's K = 32.3 mm/(A s) in docs/paper-notes.md)."""


def antiwindup_sweep(grid: bool = False, seed: int = 1) -> Sweep:
    """Fig. 13's one-change cases, or (``grid``) the open-loop run x omega_n T grid."""
    name = "fig13_grid" if grid else "fig13_cases"
    return Sweep(name, "antiwindup",
                 tuple(antiwindup_tasks(FIG13_GRID if grid else FIG13_CASES, seed)),
                 {"base": asdict(FIG13_BASE)})


# -- user grids ----------------------------------------------------------------------------
_GRID_KEYS = {
    "stability_map": {"name", "study", "omega_n_T", "stage", "alpha_c", "seeds", "margins",
                      "margin_omega_n_T", "config"},
    "antiwindup": {"name", "study", "procedure", "stage", "seeds"},
}


def _axes(d: Any, what: str) -> list[tuple[str, list[Any]]]:
    """A mapping of name -> value or list of values, as (name, values) axes."""
    if d is None:
        return []
    if not isinstance(d, Mapping):
        raise ValueError(f"{what} must be a mapping of name: value or [values]")
    out = []
    for k, v in d.items():
        vals = list(v) if isinstance(v, (list, tuple)) else [v]
        if not vals:
            raise ValueError(f"{what}.{k}: empty list")
        out.append((str(k), vals))
    return out


def _product(axes: list[tuple[str, list[Any]]]) -> list[dict[str, Any]]:
    names = [n for n, _ in axes]
    return [dict(zip(names, combo, strict=True))
            for combo in itertools.product(*(v for _, v in axes))]


def grid_sweep(spec: Mapping[str, Any], name: str = "grid") -> Sweep:
    """A user grid (a YAML mapping; docs/sweeps.md has the format and an example).

    ``study: stability_map``: every combination of the ``stage`` values (flat stage
    parameter names, SI; ``friction.coulomb_nm`` is Tfmax), ``alpha_c`` (NCT inclination,
    1/s; null: the measured curve joined at the circling radius) and ``seeds`` is an
    object: open loop -> NCT -> KPu, then the NCTF limit at each ``omega_n_T`` and,
    with ``margins``, a 1 um step at each margin at ``margin_omega_n_T``. ``config``
    changes StudyConfig fields (e.g. ``limit_rel_tol``).
    ``study: antiwindup``: every combination of ``procedure`` (ProcedureConfig fields,
    or ``compensator_C_omega_n_T``) and ``stage`` values and ``seeds`` is a Fig. 13 point.
    Parameter names are checked here, before anything is submitted.
    """
    study = spec.get("study")
    if study not in _GRID_KEYS:
        raise ValueError(f"grid: study must be one of {sorted(_GRID_KEYS)}, got {study!r}")
    unknown = set(spec) - _GRID_KEYS[study]
    if unknown:
        raise ValueError(f"grid: unknown key(s) {sorted(unknown)} for study {study}")
    name = str(spec.get("name", name))
    seeds = [int(s) for s in (spec.get("seeds") or [1])]
    stage_axes = _axes(spec.get("stage"), "stage")
    known_stage = set(flat_params(StageParams()))
    for k, _ in stage_axes:
        if k not in known_stage:
            raise ValueError(f"grid: unknown stage parameter {k!r}")
    if study == "antiwindup":
        proc_axes = _axes(spec.get("procedure"), "procedure")
        points = []
        for proc in _product(proc_axes):
            procedure_config(proc)  # checks the names
            for stage in _product(stage_axes):
                from_flat(stage)  # checks the values
                label = ", ".join(f"{k}={_label_num(v)}" for k, v in {**proc, **stage}.items())
                points.append((label or "base", proc, stage))
        tasks = [t for s in seeds for t in antiwindup_tasks(points, s)]
        return Sweep(name, "antiwindup", tuple(tasks), {"grid": plain(dict(spec)),
                                                        "base": asdict(FIG13_BASE)})
    wts = spec.get("omega_n_T")
    if not wts:
        raise ValueError("grid: a stability_map needs omega_n_T: [values in rad]")
    cfg_changes = dict(spec.get("config") or {})
    bad = set(cfg_changes) - {f.name for f in fields(StudyConfig)}
    if bad:
        raise ValueError(f"grid: unknown config field(s) {sorted(bad)}")
    cfg0 = replace(StudyConfig(), **{k: tuple(v) if isinstance(v, list) else v
                                     for k, v in cfg_changes.items()})
    margins = [float(m) for m in (spec.get("margins") or [])]
    if "margin_omega_n_T" in spec:
        cfg0 = replace(cfg0, fig19_omega_n_T=float(spec["margin_omega_n_T"]))
    alphas = spec.get("alpha_c", [None])
    alphas = list(alphas) if isinstance(alphas, (list, tuple)) else [alphas]
    items: list[tuple[StudyObject, StudyConfig]] = []
    for stage in _product(stage_axes):
        tfmax = float(stage.pop("friction.coulomb_nm", _P0.friction.coulomb_nm))
        from_flat({"friction.coulomb_nm": tfmax, **stage})  # checks the values
        rest = tuple((k, float(v)) for k, v in stage.items())
        for a in alphas:
            if a is None:
                obj = StudyObject(2, tfmax, tuple(float(w) for w in wts), rest)
            else:
                extra = (("friction.coulomb_nm", tfmax),) if tfmax != _P0.friction.coulomb_nm \
                    else ()
                obj = StudyObject(3, float(a), tuple(float(w) for w in wts), extra + rest)
            items += [(obj, replace(cfg0, seed=s)) for s in seeds]
    tasks = stability_tasks(items, {i: margins for i in range(len(items))})
    return Sweep(name, "stability", tuple(tasks), {"grid": plain(dict(spec)),
                                                   "config": asdict(cfg0)})
