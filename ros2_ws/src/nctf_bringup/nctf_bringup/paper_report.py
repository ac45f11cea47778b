"""The paper-versus-emulation report, computed from a bag alone.

The bag's experiment markers say which run was which (tags such as "fig13:with"); each
run's samples are rebuilt from the bag and measured with the tuner's own functions
(nctf_bringup.bag.extract). From those this module assembles the PaperSummary that
nctf_controller.paper_table.paper_table turns into the table, so the live tuner, the
offline script and the report share one set of claims.
"""

from __future__ import annotations

import html
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

from nctf_common.timing import SAMPLE_PERIOD_S
from nctf_controller.design import linear_zeta_limit, macro_model, zeta_prac
from nctf_controller.metrics import StaircaseResult, StepMetrics
from nctf_controller.paper_table import PaperSummary, TableRow, format_table

from .bag.extract import experiment_table
from .bag.reader import BagReader

T = SAMPLE_PERIOD_S


class ReportError(RuntimeError):
    """The bag lacks something the report needs; the message says what."""


def _runs(rows: list[dict[str, Any]], kind: str) -> list[dict[str, Any]]:
    out = [r for r in rows if r["experiment"] == kind]
    bad = [r for r in out if "error" in r]
    if bad:
        raise ReportError(f"{kind} run {bad[0]['run_id']} unreadable: {bad[0]['error']}")
    return out


def _tagged(rows: list[dict[str, Any]], kind: str, tag: str) -> list[dict[str, Any]]:
    return [r for r in _runs(rows, kind) if r["parameters"].get("tag") == tag]


def _step(r: dict[str, Any]) -> StepMetrics:
    m = dict(r["metrics"])
    m["steady_window_s"] = tuple(m["steady_window_s"])
    return StepMetrics(**m)


def _staircase(r: dict[str, Any]) -> StaircaseResult:
    return StaircaseResult(**{k: tuple(v) if isinstance(v, list) else v
                              for k, v in r["metrics"].items()})


def rows_of_last_tuning(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The runs of the bag's last run_full_tuning (all rows if it has none): experiments
    recorded around it, or an earlier tuning, must not enter its table (KPu is the
    smallest oscillating gain, the Fig. 9 limits pool trials by omega_n T)."""
    tunings = [r["run_id"] for r in rows
               if r["experiment"] == "run_full_tuning" and "start_index" not in r["parameters"]]
    return rows if not tunings else [r for r in rows if r["parent"] == tunings[-1]]


def summary_from_rows(rows: list[dict[str, Any]]) -> PaperSummary:
    """PaperSummary from experiment_table rows of a full-tuning bag (its last tuning)."""
    rows = rows_of_last_tuning(rows)
    ol = _runs(rows, "open_loop")
    if not ol:
        raise ReportError("no open_loop run in the bag")
    alpha, K = float(ol[-1]["metrics"]["alpha"]), float(ol[-1]["metrics"]["K"])
    unstable = [float(r["parameters"]["kp_a_s_per_m"]) for r in
                _runs(rows, "ultimate_gain_trial") if r["metrics"]["sustained"]]
    if not unstable:
        raise ReportError("no oscillating ultimate-gain trial in the bag")
    kpu = min(unstable)  # the search's answer: the smallest gain found to oscillate
    s = PaperSummary(alpha=alpha, K=K, kpu=kpu)
    trials: dict[float, list[dict[str, Any]]] = defaultdict(list)
    for r in _runs(rows, "stability_trial"):
        trials[float(r["parameters"]["omega_n_T"])].append(r)
    Am, Bm, Cm = macro_model(alpha, K)
    for wt, rs in sorted(trials.items()):
        limit = min((float(r["parameters"]["zeta"]) for r in rs if r["metrics"]["sustained"]),
                    default=math.inf)
        s.fig9.append((wt, limit, zeta_prac(wt / T, kpu, alpha, K),
                       linear_zeta_limit(Am, Bm, Cm, T, alpha, K, wt, 1)))
    fig11 = [r for r in _runs(rows, "step") if str(r["parameters"].get("tag", "")
                                                   ).startswith("fig11:")]
    s.fig11 = [(r["parameters"]["tag"].split(":", 1)[1], _step(r)) for r in fig11]
    for name in ("without", "with"):
        found = _tagged(rows, "step", f"fig13:{name}")
        if found:
            s.fig13[name] = _step(found[-1])
    for r in _tagged(rows, "step", "fig15"):
        s.fig15[float(r["parameters"]["height_m"])] = _step(r)
    for name in ("cold", "warm"):
        found = _tagged(rows, "staircase", f"fig16:{name}")
        if found:
            s.fig16[name] = _staircase(found[-1])
    return s


def summary_from_bag(bag_dir: Path) -> tuple[PaperSummary, list[dict[str, Any]]]:
    rows = experiment_table(BagReader(bag_dir))
    mismatched = [r for r in rows if r.get("mismatch")]
    if mismatched:
        raise ReportError(f"bag metrics differ from the tuner's live ones for "
                          f"{mismatched[0]['run_id']}: {mismatched[0]['mismatch'][:3]}")
    return summary_from_rows(rows), rows


def write_report(out: Path, rows: list[TableRow], sections: dict[str, str],
                 figures: list[Path]) -> tuple[Path, Path]:
    """report.md and report.html: the table, the named text sections, the figures."""
    out.mkdir(parents=True, exist_ok=True)
    met = sum(r.meets for r in rows)
    md = ["# NCTF ballscrew stage: paper versus emulation", "",
          f"{met} of {len(rows)} claims met. Every number below was computed from the "
          "recorded bag by the analysis code (nctf_bringup.bag.extract), not copied "
          "from the tuner.", "", format_table(rows), ""]
    for title, text in sections.items():
        md += [f"## {title}", "", text, ""]
    md += ["## Figures", ""]
    md += [f"![{f.stem}]({f.relative_to(out)})" for f in figures]
    md_path = out / "report.md"
    md_path.write_text("\n".join(md) + "\n")
    cells = "".join(
        f"<tr><td>{html.escape(r.quantity)}</td><td>{html.escape(r.paper)}</td>"
        f"<td>{html.escape(r.emulation)}</td><td>{html.escape(r.claim)}</td>"
        f"<td>{'yes' if r.meets else '<b>NO</b>'}</td></tr>" for r in rows)
    body = [f"<h1>NCTF ballscrew stage: paper versus emulation</h1><p>{met} of "
            f"{len(rows)} claims met; all numbers computed from the recorded bag.</p>",
            "<table border=1 cellpadding=4><tr><th>quantity</th><th>paper</th>"
            f"<th>emulation</th><th>claim</th><th>meets</th></tr>{cells}</table>"]
    for title, text in sections.items():
        body.append(f"<h2>{html.escape(title)}</h2><pre>{html.escape(text)}</pre>")
    body += [f'<h3>{html.escape(f.stem)}</h3><img src="{f.relative_to(out)}" width=800>'
             for f in figures]
    html_path = out / "report.html"
    html_path.write_text("<!doctype html><html><body>" + "\n".join(body) + "</body></html>")
    return md_path, html_path
