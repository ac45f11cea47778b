"""Design-space sweeps on dask.distributed (docs/sweeps.md).

``tasks`` says what a sweep computes (pure core functions, no ROS), ``runner`` runs it
on an embedded LocalCluster or an existing scheduler, storing every result as it comes
(``store``: one resumable YAML-stream file per sweep), ``maps`` turns the results into
the studies' summaries and figures. ``cli`` is the shared command line of
`sweep` (nctf_bringup.sweeps.cli; scripts/sweep.py, scripts/section6_studies.py) and
scripts/fig13_study.py.
"""

from .maps import study_results
from .runner import ProgressBar, SweepOutcome, decode, run_sweep, sweep_client
from .store import SweepFile, read_sweep_file
from .tasks import (
    FIG13_CASES,
    FIG13_GRID,
    AntiwindupPoint,
    Sweep,
    Task,
    antiwindup_sweep,
    fig9_sweep,
    grid_sweep,
    section6_sweep,
)

__all__ = [
    "FIG13_CASES",
    "FIG13_GRID",
    "AntiwindupPoint",
    "ProgressBar",
    "Sweep",
    "SweepFile",
    "SweepOutcome",
    "Task",
    "antiwindup_sweep",
    "decode",
    "fig9_sweep",
    "grid_sweep",
    "read_sweep_file",
    "run_sweep",
    "section6_sweep",
    "sweep_client",
    "study_results",
]
