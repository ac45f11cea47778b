"""Bringing the graph up and down (scripts/graph.py) and the CLI (scripts/nctf_cli.py).

Every test holds its own ROS_DOMAIN_ID, discovers on localhost only, keeps its run dir
in tmp_path and stops whatever it started by PID in a finally.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from graph_helpers import (
    REPO,
    REPO_INSTALL,
    Graph,
    RosProcess,
    domain_id,
    graph,  # scripts/graph.py
    ros_env,
    stop_pid,
)

GRAPH = [sys.executable, str(REPO / "scripts" / "graph.py")]
CLI = [sys.executable, str(REPO / "scripts" / "nctf_cli.py")]
pytestmark = pytest.mark.slow


def run(cmd: list[str], timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout,
                          stdin=subprocess.DEVNULL, start_new_session=True)


def opts(dom: int, run_dir: Path) -> list[str]:
    return ["--domain-id", str(dom), "--run-dir", str(run_dir), "--install", str(REPO_INSTALL)]


def pids_of(run_dir: Path) -> dict[str, int]:
    state = json.loads((run_dir / "graph.json").read_text())
    return {n["key"]: n["pid"] for n in state["nodes"]}


def assert_all_gone(pids: dict[str, int], dom: int) -> None:
    deadline = time.monotonic() + 10
    while any(graph.is_running(p) for p in pids.values()) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not [k for k, p in pids.items() if graph.is_running(p)], "a node survived"
    assert not [k for k, p in pids.items() if graph.group_members(p)], "its group survived"
    assert graph.find_strays(dom, REPO_INSTALL) == []


def cleanup(pids: dict[str, int]) -> None:
    for p in pids.values():
        if graph.is_running(p):
            stop_pid(p, grace_s=5)


@pytest.mark.parametrize(("flags", "keys"), [
    ((), {"stage", "tuner"}),  # the default: the composed stage process and the tuner
    (("--separate",), {"sim", "controller", "tuner"}),
])
def test_graph_up_status_twice_down_leaves_no_strays(tmp_path, flags, keys):
    run_dir = tmp_path / "run"
    pids: dict[str, int] = {}
    with domain_id() as dom:
        o = opts(dom, run_dir)
        try:
            up = run([*GRAPH, *o, "up", *flags])
            assert up.returncode == 0, up.stdout + up.stderr
            assert f"graph ready on ROS_DOMAIN_ID={dom}" in up.stdout
            pids = pids_of(run_dir)
            assert set(pids) == keys
            for p in pids.values():  # each node leads its own session and process group
                assert graph.is_running(p)
                assert os.getpgid(p) == p and os.getsid(p) == p

            again = run([*GRAPH, *o, "up"])  # idempotent: nothing new started
            assert again.returncode == 0 and "already up" in again.stdout, again.stderr
            assert pids_of(run_dir) == pids

            st = run([*GRAPH, *o, "status"])
            assert st.returncode == 0 and st.stdout.count("running") == len(keys), st.stdout

            cli = run([*CLI, *o, "status"], timeout=60)
            assert cli.returncode == 0, cli.stdout + cli.stderr
            for name in ("ballscrew_sim: up", "nctf_controller: up", "nctf_tuner: up",
                         "position_mm:", "mode: idle", "time_mode: lockstep"):
                assert name in cli.stdout, cli.stdout
            # `nctf status | head -3` with the reader gone: the shell's SIGPIPE status and
            # no traceback (it printed a BrokenPipeError's)
            closed = cli_into_closed_pipe([*CLI, *o, "status"])
            assert closed.returncode == 141 and "Traceback" not in closed.stderr, \
                closed.stderr

            os.kill(pids["tuner"], signal.SIGKILL)  # a node dies: `up` refuses, `down` copes
            assert _wait_gone(pids["tuner"])
            broken = run([*GRAPH, *o, "up"])
            assert broken.returncode == 1 and "down" in broken.stderr, broken.stdout

            down = run([*GRAPH, *o, "down"])
            assert down.returncode == 0, down.stdout + down.stderr
            assert "no strays" in down.stdout
            assert not (run_dir / "graph.json").exists()
            assert_all_gone(pids, dom)

            gone = run([*CLI, *o, "--wait", "2", "status"], timeout=60)
            assert gone.returncode == 2, gone.stdout + gone.stderr
            assert f"the graph is not up on ROS_DOMAIN_ID={dom}" in gone.stderr
        finally:
            cleanup(pids)


def _wait_gone(pid: int, timeout: float = 5.0) -> bool:
    deadline = time.monotonic() + timeout
    while graph.is_running(pid):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.05)
    return True


def test_cli_without_a_graph_says_so_clearly(tmp_path):
    with domain_id() as dom:
        o = opts(dom, tmp_path / "run")
        res = run([*CLI, *o, "--wait", "1", "reset", "--position-mm", "5"], timeout=60)
        assert res.returncode == 2
        assert f"the graph is not up on ROS_DOMAIN_ID={dom}: no service /stage/reset" \
            in res.stderr
        assert "./scripts/graph.py up" in res.stderr
        st = run([*GRAPH, *o, "status"])
        assert st.returncode == 3 and "no graph started" in st.stdout
        down = run([*GRAPH, *o, "down"])
        assert down.returncode == 0 and "nothing to stop" in down.stdout


@pytest.mark.parametrize("where", ["ros2 run", "venv PATH"])
def test_graph_and_nctf_are_commands_of_the_install_and_the_venv(tmp_path, where):
    """`ros2 run nctf_bringup graph|nctf` runs these executables in a sourced shell;
    scripts/setup.sh puts the same names on the venv's PATH, for any shell."""
    with domain_id() as dom:
        if where == "ros2 run":
            bins = REPO_INSTALL / "nctf_bringup" / "lib" / "nctf_bringup"
            env = ros_env(install=REPO_INSTALL, domain=dom)
        else:
            bins = Path(sys.executable).parent
            env = {k: v for k, v in os.environ.items()
                   if k not in ("PYTHONPATH", "AMENT_PREFIX_PATH", "LD_LIBRARY_PATH")}
        o = opts(dom, tmp_path / "run")
        st = subprocess.run([str(bins / "graph"), *o, "status"], capture_output=True,
                            text=True, timeout=60, env=env, stdin=subprocess.DEVNULL)
        assert st.returncode == 3, st.stdout + st.stderr
        assert f"no graph started from here on ROS_DOMAIN_ID={dom}" in st.stdout
        cli = subprocess.run([str(bins / "nctf"), *o, "--wait", "1", "status"],
                             capture_output=True, text=True, timeout=60, env=env,
                             stdin=subprocess.DEVNULL)
        assert cli.returncode == 2, cli.stdout + cli.stderr
        assert f"the graph is not up on ROS_DOMAIN_ID={dom}" in cli.stderr


def test_interrupted_up_stops_what_it_started(tmp_path):
    run_dir = tmp_path / "run"
    state = run_dir / "graph.json"
    pids: dict[str, int] = {}
    with domain_id() as dom:
        proc = subprocess.Popen([*GRAPH, *opts(dom, run_dir), "up"], stdout=subprocess.PIPE,
                                stderr=subprocess.STDOUT, text=True, start_new_session=True)
        try:
            deadline = time.monotonic() + 60
            while not state.exists() and proc.poll() is None and time.monotonic() < deadline:
                time.sleep(0.02)  # the state file is written as soon as the nodes exist
            assert state.exists(), proc.communicate(timeout=30)[0]
            pids = pids_of(run_dir)
            proc.send_signal(signal.SIGTERM)  # as `timeout` or a closed terminal would
            out = proc.communicate(timeout=60)[0]
            if "graph ready" not in out:  # it was still waiting: it cleaned up
                assert proc.returncode == 1 and "interrupted" in out, out
                assert not state.exists()
            else:  # it finished before the signal: down must clean up
                assert run([*GRAPH, *opts(dom, run_dir), "down"]).returncode == 0
            assert_all_gone(pids, dom)
        finally:
            if proc.poll() is None:
                stop_pid(proc.pid, popen=proc, grace_s=5)
            cleanup(pids)


def test_graph_api_starts_and_stops_its_nodes_and_refuses_a_foreign_node(tmp_path):
    with domain_id() as dom:
        with Graph(dom, run_dir=tmp_path / "g", nodes=("sim",), install=REPO_INSTALL) as g:
            (sim,) = g.procs
            assert g.alive() == {"sim": True}
            assert g.env["ROS_DOMAIN_ID"] == str(dom)
            assert g.env["NCTF_DISCOVERY"] == g.discovery
        assert not graph.is_running(sim.pid) and graph.group_members(sim.pid) == []
        assert sim.popen.returncode is not None

        # A node of ours on the domain that this Graph did not start: refused, not touched.
        exe = REPO_INSTALL / "ballscrew_sim" / "lib" / "ballscrew_sim" / "sim_node"
        env = ros_env(REPO_INSTALL, dom, ros_home=tmp_path / "ros")
        with RosProcess([str(exe)], env, tmp_path / "foreign.log", deadline_s=60) as foreign:
            child = _child_of(foreign.pid)
            with pytest.raises(graph.GraphError, match=f"pid {child}"):
                Graph(dom, run_dir=tmp_path / "g2", nodes=("sim",),
                      install=REPO_INSTALL).start()
            assert graph.is_running(child)


def test_a_node_stopped_as_it_starts_stops_on_the_sigint(tmp_path):
    """A SIGINT in a node's first milliseconds stops it. With PYTHONWARNINGS in the
    graph's environment the interpreter imported warnings at start-up, a SIGINT during
    that import was swallowed ("'import warnings' failed"), and the node ran on until
    the SIGKILL 10 s later (Ctrl-C on `graph up` as it starts, a test stopping a node it
    has just started). The delays sweep the interpreter's start-up."""
    exe = REPO_INSTALL / "ballscrew_sim" / "lib" / "ballscrew_sim" / "sim_node"
    with domain_id() as dom:
        env = ros_env(REPO_INSTALL, dom, ros_home=tmp_path / "ros")
        for delay_ms in range(0, 120, 8):
            p = subprocess.Popen([str(exe)], env=env, stdout=subprocess.DEVNULL,
                                 stderr=subprocess.DEVNULL, stdin=subprocess.DEVNULL,
                                 start_new_session=True)
            time.sleep(delay_ms / 1000)
            res = graph.stop_pid(p.pid, popen=p, grace_s=3.0)
            assert res.how == "sigint", (delay_ms, res)


def cli_into_closed_pipe(cmd: list[str]) -> subprocess.CompletedProcess:
    """Run cmd with its stdout a pipe whose reader has already gone."""
    r, w = os.pipe()
    os.close(r)
    try:
        return subprocess.run(cmd, stdout=w, stderr=subprocess.PIPE, text=True, timeout=60,
                              stdin=subprocess.DEVNULL)
    finally:
        os.close(w)


def _child_of(pid: int, timeout: float = 10.0) -> int:
    """The command `timeout` (RosProcess) started."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        kids = Path(f"/proc/{pid}/task/{pid}/children").read_text().split()
        if kids:
            return int(kids[0])
        time.sleep(0.02)
    raise AssertionError("no child")
