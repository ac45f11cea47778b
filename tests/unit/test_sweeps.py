"""The sweep runner on dask.distributed (nctf_bringup.sweeps, docs/sweeps.md).

One small stability grid (two friction conditions, two omega_n*T, one margin: 8 tasks)
is run on an embedded LocalCluster with 1 and with 2 workers, resumed from a cut file,
and run through a real `dask scheduler` with two `dask worker` processes on 127.0.0.1;
every run must store the same results, field by field. Failures, the file format and
grid checking have their own tests.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml
from nctf_bringup.sweeps import (
    antiwindup_sweep,
    grid_sweep,
    read_sweep_file,
    run_sweep,
    section6_sweep,
    sweep_client,
)
from nctf_controller.studies import StudyConfig, StudyObject, design_object

ROOT = Path(__file__).resolve().parents[2]
SRC = [str(ROOT / "ros2_ws/src" / p) for p in ("ballscrew_sim", "nctf_controller",
                                                "nctf_bringup")]
VENV_BIN = Path(sys.executable).parent

GRID = {
    "study": "stability_map",
    "omega_n_T": [0.02, 0.25],
    "stage": {"friction.coulomb_nm": [0.023, 0.046]},
    "margins": [0.3],
    "margin_omega_n_T": 0.25,
}
"""Two ballscrew objects (half and all of Table 1's Tfmax), two map points, one step."""


def _canonical(path: Path) -> tuple[dict, list[dict]]:
    """Header and records without what may differ between runs (timing, worker)."""
    header, records = read_sweep_file(path)
    return header, [{k: v for k, v in r.items() if k not in ("elapsed_s", "worker")}
                    for r in records]


@pytest.fixture(scope="module")
def two_workers():
    """One embedded LocalCluster of 2 workers for the module's in-process sweeps (a
    cluster's start-up is most of a small sweep's time)."""
    with sweep_client(workers=2) as client:
        yield client


@pytest.fixture(scope="module")
def two_worker_file(tmp_path_factory, two_workers) -> Path:
    path = tmp_path_factory.mktemp("sweeps") / "grid.sweep.yaml"
    out = run_sweep(grid_sweep(GRID), path, client=two_workers)
    assert out.workers == 2 and out.computed == 8 and not out.failed
    return path


def test_one_and_two_workers_store_the_same_results_field_by_field(two_worker_file, tmp_path):
    path = tmp_path / "grid.sweep.yaml"
    out = run_sweep(grid_sweep(GRID), path, workers=1)
    assert out.workers == 1 and out.computed == 8
    h1, r1 = _canonical(path)
    h2, r2 = _canonical(two_worker_file)
    assert h1 == h2
    assert [r["key"] for r in r1] == [t["key"] for t in h1["tasks"]]  # task order
    assert r1 == r2  # every field of every result, exactly (fixed seeds, fresh plants)
    # ... and both two workers were used in the 2-worker run
    _, raw = read_sweep_file(two_worker_file)
    assert len({r["worker"] for r in raw}) == 2


def test_results_are_the_core_functions_own(two_worker_file):
    # A worker's design equals the same core call in this process, and the map's
    # physics holds: more Coulomb friction, higher KPu (Section 6 Case 2's trend).
    _, records = read_sweep_file(two_worker_file)
    designs = {r["params"]["value"]: r["result"] for r in records if r["kind"] == "design"}
    cfg = StudyConfig()
    d = design_object(StudyObject(2, 0.023, (0.02, 0.25)), cfg)
    assert d.kpu == designs[0.023]["kpu"] and designs[0.023]["K"] == d.K
    assert designs[0.046]["kpu"] > designs[0.023]["kpu"]
    limits = [r["result"] for r in records if r["kind"] == "limit"]
    assert all(r["status"] == "limit" for r in limits)
    for r in limits:  # friction stabilises: NCTF limit far above the linear one
        lin = r["zeta_linear_macro"]
        assert lin == "inf" or r["zeta_limit"] > 2.0 * lin


def test_the_file_is_a_yaml_stream_and_a_cut_last_line_is_dropped(two_worker_file, tmp_path):
    docs = list(yaml.safe_load_all(two_worker_file.read_text()))
    assert docs[0]["format"] == "nctf-sweep/1" and len(docs[0]["tasks"]) == 8
    assert len(docs) == 9 and all(d["status"] == "ok" for d in docs[1:])
    text = two_worker_file.read_text()
    cut = tmp_path / "cut.sweep.yaml"
    cut.write_text(text[: len(text) - 40])  # the last document loses its end
    header, records = read_sweep_file(cut)
    assert len(records) == 7 and header == docs[0]


def test_an_interrupted_sweep_resumes_from_what_is_stored(two_worker_file, two_workers,
                                                          tmp_path):
    # What an interrupt leaves: the header, some finished tasks, maybe half a line.
    lines = two_worker_file.read_text().splitlines(keepends=True)
    first = next(i for i, line in enumerate(lines) if line.startswith("--- "))
    kept = lines[first + 1:first + 4]  # 3 task documents (task order: design, limit, limit)
    path = tmp_path / "grid.sweep.yaml"
    path.write_text("".join(lines[:first + 1] + kept) + lines[first + 4][:50])
    out = run_sweep(grid_sweep(GRID), path, client=two_workers)
    assert (out.reused, out.computed) == (3, 5)
    assert _canonical(path) == _canonical(two_worker_file)


def test_a_sigint_stops_the_cli_and_the_same_command_resumes(two_worker_file, tmp_path):
    grid = tmp_path / "grid.yaml"
    grid.write_text(yaml.safe_dump(GRID))
    cmd = [sys.executable, str(ROOT / "scripts/sweep.py"), "grid", str(grid), "--out",
           str(tmp_path), "--workers", "2"]
    path = tmp_path / "grid.sweep.yaml"
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 240.0
        while time.monotonic() < deadline and proc.poll() is None:
            if path.exists() and len(read_sweep_file(path)[1]) >= 1:
                break
            time.sleep(0.2)
        assert proc.poll() is None, proc.communicate()[1][-2000:]
        os.kill(proc.pid, signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err[-2000:]
    assert "the same command resumes" in err
    stored = len(read_sweep_file(path)[1])
    assert 1 <= stored < 8
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300, check=False)
    assert again.returncode == 0, again.stderr[-2000:]
    assert f"{8 - stored} task(s) run, {stored} reused" in again.stdout
    assert _canonical(path) == _canonical(two_worker_file)


def test_a_failed_task_is_reported_with_its_parameters_and_the_others_are_kept(tmp_path):
    # alpha_c = 1e6 1/s: no join point of the measured deceleration curve is that steep,
    # so that object's design raises in the worker (nct_with_inclination).
    grid = tmp_path / "bad.yaml"
    grid.write_text(yaml.safe_dump({"study": "stability_map", "omega_n_T": [0.1],
                                    "alpha_c": [505.0, 1.0e6]}))
    p = subprocess.run([sys.executable, str(ROOT / "scripts/sweep.py"), "grid", str(grid),
                        "--out", str(tmp_path), "--workers", "2"],
                       capture_output=True, text=True, timeout=300, check=False)
    assert p.returncode == 1, p.stderr[-2000:]
    assert "FAILED design case=3 value=1000000.0 seed=1" in p.stderr
    assert '"value": 1000000.0' in p.stderr and "no join point" in p.stderr
    assert "1 task(s) not run because a task they need failed" in p.stderr
    assert "4/4 100%" in p.stderr  # the progress bar counts the task not run as done
    _, records = read_sweep_file(tmp_path / "bad.sweep.yaml")
    status = {r["key"]: r["status"] for r in records}
    assert status == {"design case=3 value=505.0 seed=1": "ok",
                      "limit case=3 value=505.0 seed=1 omega_n_T=0.1": "ok",
                      "design case=3 value=1000000.0 seed=1": "failed"}
    failed = next(r for r in records if r["status"] == "failed")
    assert "ValueError" in failed["error"] and "nct_with_inclination" in failed["traceback"]


def test_grid_names_and_values_are_checked_before_anything_runs():
    with pytest.raises(ValueError, match="unknown stage parameter"):
        grid_sweep({"study": "stability_map", "omega_n_T": [0.1],
                    "stage": {"friction.coulomb": [0.1]}})
    with pytest.raises(ValueError, match="static_ratio"):
        grid_sweep({"study": "stability_map", "omega_n_T": [0.1],
                    "stage": {"friction.static_ratio": [0.5]}})
    with pytest.raises(ValueError, match="unknown procedure parameter"):
        grid_sweep({"study": "antiwindup", "procedure": {"margin_of_safety": [0.5]}})
    with pytest.raises(ValueError, match="study must be one of"):
        grid_sweep({"study": "bode"})
    example = grid_sweep(yaml.safe_load((ROOT / "scripts/grids/friction_map.yaml").read_text()))
    assert len(example.tasks) == 66  # as its comment says


def test_the_paper_sweeps_have_the_papers_grids():
    s6 = section6_sweep()
    kinds = [t.kind for t in s6.tasks]
    # 12 objects; 4 omega_n T each except the two nominal ones (6); Fig. 19's 6 margins
    assert (kinds.count("design"), kinds.count("limit"), kinds.count("margin")) == (12, 52, 6)
    assert len(antiwindup_sweep().tasks) == 16 and len(antiwindup_sweep(grid=True).tasks) == 36


def test_fig13_points_windup_overshoots_only_at_a_high_omega_n_t(two_workers, tmp_path):
    # README (Fig. 13 study): C at omega_n T 0.1 hardly overshoots without antiwindup
    # (0.09%), at 0.3 it overshoots by percent; with the antiwindup under the paper's 0.01%.
    spec = {"study": "antiwindup", "procedure": {"compensator_C_omega_n_T": [0.1, 0.3]}}
    out = run_sweep(grid_sweep(spec, name="aw"), tmp_path / "aw.sweep.yaml",
                    client=two_workers)
    assert not out.failed
    lo, hi = (out.values[f"antiwindup compensator_C_omega_n_T={w} seed=1"] for w in (0.1, 0.3))
    assert lo.overshoot_without < 0.005 and hi.overshoot_without > 0.03
    assert hi.overshoot_with < 1e-4 and lo.overshoot_with < 1e-4
    assert hi.reach_with_s is not None


# -- a real cluster: `dask scheduler` and two `dask worker`s on 127.0.0.1 ------------------
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _live_in_groups(pgids: set[int]) -> list[int]:
    """PIDs of the processes still running (not zombies) in these process groups."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if fields[0] != "Z" and int(fields[2]) in pgids:
            out.append(int(stat.parent.name))
    return out


def _stop(procs: list[subprocess.Popen]) -> None:
    """SIGTERM each process group we started (setsid: group id = our PID), then SIGKILL."""
    for p in procs:
        if p.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(p.pid, signal.SIGTERM)
    deadline = time.monotonic() + 20.0
    for p in procs:
        with contextlib.suppress(subprocess.TimeoutExpired):
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
    for p in procs:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(p.pid, signal.SIGKILL)  # the group: a worker's nanny child too
        if p.poll() is None:
            p.wait(timeout=10)


def test_a_sweep_through_a_scheduler_stores_the_local_clusters_results(two_worker_file,
                                                                        tmp_path):
    port = _free_port()
    addr = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(SRC + [os.environ.get("PYTHONPATH", "")])}
    dask = str(VENV_BIN / "dask")
    logs = [(tmp_path / f"{n}.log").open("w") for n in ("scheduler", "worker1", "worker2")]
    procs: list[subprocess.Popen] = []
    try:
        procs.append(subprocess.Popen(
            [dask, "scheduler", "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
            stdout=logs[0], stderr=subprocess.STDOUT, env=env, start_new_session=True))
        for log in logs[1:]:
            procs.append(subprocess.Popen(
                [dask, "worker", addr, "--host", "127.0.0.1", "--nthreads", "1",
                 "--nworkers", "1", "--no-dashboard", "--memory-limit", "0"],
                stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True))
        grid = tmp_path / "grid.yaml"
        grid.write_text(yaml.safe_dump(GRID))
        p = subprocess.run([sys.executable, str(ROOT / "scripts/sweep.py"), "grid", str(grid),
                            "--out", str(tmp_path), "--scheduler", addr],
                           capture_output=True, text=True, timeout=400, check=False)
        assert p.returncode == 0, p.stderr[-3000:]
        assert "with 2 worker(s): 8 task(s) run" in p.stdout
        assert _canonical(tmp_path / "grid.sweep.yaml") == _canonical(two_worker_file)
        _, raw = read_sweep_file(tmp_path / "grid.sweep.yaml")
        assert {r["worker"].rsplit(":", 1)[0] for r in raw} == {"tcp://127.0.0.1"}
        assert len({r["worker"] for r in raw}) == 2
    finally:
        _stop(procs)
        for log in logs:
            log.close()
    for p in procs:  # every process we started and its group (a worker's nanny child) gone
        assert p.poll() is not None
    deadline = time.monotonic() + 10.0
    while _live_in_groups({p.pid for p in procs}) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _live_in_groups({p.pid for p in procs})
