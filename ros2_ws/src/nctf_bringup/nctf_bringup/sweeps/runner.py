"""Run a sweep's tasks on dask.distributed, storing each result as it arrives.

Default: an embedded ``LocalCluster`` on 127.0.0.1 with one single-threaded worker
process per core (the plant and controller cores hold the GIL, so processes, not
threads). ``scheduler="tcp://HOST:PORT"`` uses an existing cluster instead; its workers
must import the same ``ros2_ws/src`` packages (docs/sweeps.md has the recipe).

Why the runner chains dependent tasks itself rather than handing Dask a graph: a limit
point is submitted with its design's *value* once the design is stored, so a failed
design is reported once with its parameters and its points are "not run" (not each a
copy of the design's error), and every ready task is equally cheap to place on any
worker (no data-locality pull towards the worker that made the design).
Results do not depend on the number of workers or the order of completion: every task
builds a fresh plant with a fixed seed, and the file is rewritten in task order at the end.
"""

from __future__ import annotations

import contextlib
import logging
import math
import os
import sys
import time
import traceback
import uuid
from collections import defaultdict
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from nctf_controller.studies import LimitPoint, MarginResponse, ObjectDesign, StudyObject

from .store import SweepFile
from .tasks import AntiwindupPoint, Sweep, Task, plain, unplain

__all__ = ["ProgressBar", "SweepOutcome", "decode", "run_sweep"]

Progress = Callable[[int, int, str], None]
"""progress(tasks done, tasks to do in this run, label of the task just finished)."""


class ProgressBar:
    """A text progress bar with ETA on stderr (redrawn in place on a terminal)."""

    def __init__(self, width: int = 30) -> None:
        self.width = width
        self.t0 = time.perf_counter()
        self.tty = sys.stderr.isatty()

    def __call__(self, done: int, total: int, label: str) -> None:
        elapsed = time.perf_counter() - self.t0
        frac = done / total if total else 1.0
        eta = elapsed / done * (total - done) if done else math.nan
        fill = round(self.width * frac)
        line = (f"[{'#' * fill}{'.' * (self.width - fill)}] {done}/{total} {frac:4.0%} "
                f"{elapsed:6.1f} s, ETA {eta:5.1f} s  {label}")
        if self.tty:
            sys.stderr.write("\r\033[K" + line + ("\n" if done == total else ""))
        else:
            sys.stderr.write(line + "\n")
        sys.stderr.flush()


def decode(kind: str, result: dict[str, Any]) -> Any:
    """A stored result back as the core function's dataclass."""
    r = unplain(result)
    if kind == "design":
        o = r.pop("obj")
        obj = StudyObject(int(o["case"]), float(o["value"]), tuple(o["omega_n_T"]),
                          tuple((str(k), float(v)) for k, v in o["stage"]))
        return ObjectDesign(obj=obj, **r)
    cls = {"limit": LimitPoint, "margin": MarginResponse, "antiwindup": AntiwindupPoint}
    if kind not in cls:
        raise ValueError(f"unknown task kind {kind!r}")
    return cls[kind](**r)


def _run_task(fn: Callable[..., Any], *args: Any) -> tuple[Any, float, str]:
    """On the worker: the core function's result, its wall time (s) and the worker."""
    try:
        from distributed import get_worker

        where = get_worker().address
    except ValueError:  # not in a worker (called directly)
        where = "local"
    t0 = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - t0, where


@dataclass
class SweepOutcome:
    """What one run of a sweep left in its file.

    Attributes
    ----------
    path : Path
        The results file.
    values : dict
        Task key -> decoded result, for every task stored "ok" (reused or computed).
    failed : list of dict
        The records of the tasks that failed (key, params, error, traceback).
    not_run : list of str
        Keys of the tasks whose needed task failed.
    computed, reused : int
        Tasks run now, and taken from the file.
    workers : int
        Workers of the cluster.
    wall_time_s : float
        From the first submission to the last result (s); cluster start-up excluded.
    """

    path: Path
    values: dict[str, Any]
    failed: list[dict[str, Any]] = field(default_factory=list)
    not_run: list[str] = field(default_factory=list)
    computed: int = 0
    reused: int = 0
    workers: int = 0
    wall_time_s: float = 0.0


@contextlib.contextmanager
def sweep_client(scheduler: str | None = None, workers: int | None = None) -> Iterator[Any]:
    """A Dask client: on ``scheduler`` if given, else on an embedded LocalCluster with
    ``workers`` (default: one per core) single-threaded processes on 127.0.0.1."""
    from distributed import Client, LocalCluster

    if scheduler is not None:
        with Client(scheduler, timeout="30s") as client:
            client.wait_for_workers(1, timeout=60)
            yield client
        return
    n = workers or os.cpu_count() or 1
    with LocalCluster(n_workers=n, threads_per_worker=1, processes=True, host="127.0.0.1",
                      dashboard_address=None, silence_logs=logging.ERROR) as cluster, \
            Client(cluster) as client:
        client.wait_for_workers(n, timeout=120)
        yield client


def _label(t: Task) -> str:
    return t.key.split(" seed=")[0] if t.kind == "antiwindup" else t.key


def run_sweep(
    sweep: Sweep,
    path: Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    client: Any = None,
    progress: Progress | None = None,
    fresh: bool = False,
) -> SweepOutcome:
    """Run the tasks of ``sweep`` not yet stored in ``path``; return all stored results.

    Parameters
    ----------
    sweep : Sweep
    path : Path
        The results file (created, or resumed: stored "ok" results with the same digest
        are kept, failed and missing tasks run).
    scheduler : str, optional
        ``tcp://HOST:PORT`` of an existing Dask scheduler.
    workers : int, optional
        Worker processes of the embedded LocalCluster (default: one per core).
    client : distributed.Client, optional
        An existing client to use (then neither of the two above).
    progress : callable, optional
        ``progress(done, total, label)`` after each task of this run.
    fresh : bool
        Ignore what the file holds and start over.

    A KeyboardInterrupt stops the sweep: what finished is in the file, and the same call
    resumes from there.
    """
    store = SweepFile(path)
    kept = store.open(sweep, fresh=fresh)
    values: dict[str, Any] = {k: decode(r["kind"], r["result"]) for k, r in kept.items()}
    by_key = {t.key: t for t in sweep.tasks}
    for k, v in values.items():  # a design stored from a narrower grid: today's object
        if by_key[k].kind == "design":
            v.obj = by_key[k].args[0]
    dependents: dict[str, list[Task]] = defaultdict(list)
    for t in sweep.tasks:
        if t.needs is not None:
            dependents[t.needs].append(t)
    todo = [t for t in sweep.tasks if t.key not in kept]
    out = SweepOutcome(Path(path), values, reused=len(kept))
    done = 0
    complete = False
    ctx = contextlib.nullcontext(client) if client is not None else sweep_client(scheduler,
                                                                                 workers)
    try:
        with ctx as cl:
            from distributed import as_completed

            out.workers = len(cl.scheduler_info()["workers"])
            token = uuid.uuid4().hex[:8]
            pending: dict[Any, Task] = {}
            ac = as_completed()
            t0 = time.perf_counter()

            def submit(t: Task) -> None:
                args = (values[t.needs], *t.args) if t.needs is not None else t.args
                f = cl.submit(_run_task, t.fn, *args, key=f"{t.key} #{token}", pure=False,
                              priority=t.priority)
                pending[f] = t
                ac.add(f)

            def tick(label: str) -> None:
                nonlocal done
                done += 1
                if progress is not None:
                    progress(done, len(todo), label)

            def skip(t: Task, why: str) -> None:
                for d in dependents[t.key]:
                    if d.key not in kept:
                        out.not_run.append(d.key)
                        tick(f"not run: {d.key} ({why})")
                        skip(d, why)

            for t in sorted((t for t in todo if t.needs is None or t.needs in values),
                            key=lambda t: -t.priority):
                submit(t)
            for f in ac:
                t = pending.pop(f)
                rec: dict[str, Any] = {"key": t.key, "kind": t.kind, "digest": t.digest,
                                       "params": t.params}
                if f.status == "finished":
                    value, elapsed, where = f.result()
                    rec.update(status="ok", result=asdict(value), elapsed_s=elapsed,
                               worker=where)
                    store.append(rec)
                    values[t.key] = value
                    out.computed += 1
                    tick(_label(t))
                    for d in dependents[t.key]:
                        if d.key not in kept:
                            submit(d)
                else:
                    exc = f.exception()
                    tb = "".join(traceback.format_exception(type(exc), exc, f.traceback()))
                    rec.update(status="failed", error=f"{type(exc).__name__}: {exc}",
                               traceback=tb, elapsed_s=None, worker=None)
                    store.append(rec)
                    out.failed.append(plain(rec))
                    out.computed += 1
                    tick(f"FAILED: {t.key}")
                    skip(t, f"{t.key} failed")
                f.release()
            out.wall_time_s = time.perf_counter() - t0
            complete = True
    finally:
        store.close(compact=complete)
    return out
