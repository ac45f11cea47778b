"""The workspace builds from scratch, installs what `ros2 run` needs, and fails loudly.

The interface package is checked in the install scripts/setup.sh built (from scratch on
a fresh clone, as CI runs): building nctf_msgs a second time here took 79 s of the
suite. The Python packages are built again from scratch into an empty folder, on top
of that install, so that their own packaging (setup.py, entry points, ament markers) is
what is checked. Slow: marked `slow`.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import textwrap
from pathlib import Path

import pytest
from graph_helpers import (
    EXECUTABLES,
    PACKAGES,
    REPO_INSTALL,
    WS_SRC,
    RosProcess,
    colcon_build,
    domain_id,
    python_exe,
    ros_env,
    run_peer,
)

pytestmark = pytest.mark.slow

MSGS = ("StageState", "StageTruth", "CurrentCommand", "ControllerState",
        "PositionReference", "ExperimentMarker", "TimingStats")
PYTHON_PACKAGES = ("nctf_common", "ballscrew_sim", "nctf_controller", "nctf_bringup")
SRVS = ("RunOpenLoop", "FindUltimateGain", "DesignCompensators", "CheckStabilityLimit",
        "RunStep", "RunResolutionTest", "RunWarmUp", "RunFullTuning", "SetControllerMode",
        "ResetStage", "SetFrictionCondition", "LoadNct", "StartRecording", "StopRecording")


@pytest.fixture(scope="module")
def fresh_install(tmp_path_factory) -> Path:
    """colcon build of ros2_ws/src's Python packages into an empty folder, with the set-up's
    install (its nctf_msgs) as the only other workspace."""
    base = tmp_path_factory.mktemp("ws")
    result = colcon_build(WS_SRC, base, ros_env(install=REPO_INSTALL),
                          packages=PYTHON_PACKAGES)
    assert result.returncode == 0, (
        f"colcon build failed ({result.returncode}):\n{result.stdout[-6000:]}\n"
        f"{result.stderr[-6000:]}")
    return base / "install"


def test_build_from_scratch_installs_every_package_with_its_ament_index_marker(
        fresh_install):
    for pkg in PACKAGES:
        install = REPO_INSTALL if pkg == "nctf_msgs" else fresh_install
        assert (install / pkg / "share" / pkg / "package.xml").is_file()
        marker = (install / pkg / "share" / "ament_index" / "resource_index"
                  / "packages" / pkg)
        assert marker.is_file(), f"ament index marker missing for {pkg}"
    assert not (fresh_install / "nctf_msgs").exists()  # only what was asked was built
    rosidl = (REPO_INSTALL / "nctf_msgs" / "share" / "ament_index" / "resource_index"
              / "rosidl_interfaces" / "nctf_msgs")
    listed = rosidl.read_text().split()
    assert {f"msg/{m}.msg" for m in MSGS} <= set(listed)
    assert {f"srv/{s}.srv" for s in SRVS} <= set(listed)


def test_executables_are_installed_under_lib_pkg_where_ros2_run_looks(fresh_install):
    for pkg, exes in EXECUTABLES.items():
        for exe in exes:
            path = fresh_install / pkg / "lib" / pkg / exe
            assert path.is_file(), f"{path} missing"
            assert os.access(path, os.X_OK), f"{path} not executable"


def test_generated_message_and_service_types_import_in_a_fresh_process():
    code = textwrap.dedent(f"""
        import array, json, importlib
        msg = importlib.import_module("nctf_msgs.msg")
        srv = importlib.import_module("nctf_msgs.srv")
        for name in {MSGS!r}:
            getattr(msg, name)()
        for name in {SRVS!r}:
            t = getattr(srv, name)
            t.Request(); t.Response()
        r = srv.RunOpenLoop.Response()
        r.time_s = [0.0, 2e-4]
        s = msg.StageState(sample_index=7, position_m=1.24e-9)
        print(json.dumps({{
            "file": msg.__file__,
            "mode": msg.ControllerState.MODE_P_NCTF,
            "curve_is_array": isinstance(r.time_s, array.array),
            "success_default": r.success,
            "sample_index": s.sample_index,
        }}))
    """)
    env = ros_env(install=REPO_INSTALL)
    out = subprocess.run([python_exe(), "-c", code], env=env, capture_output=True,
                         text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout.strip().splitlines()[-1])
    assert info["file"].startswith(str(REPO_INSTALL)), "imported a different nctf_msgs"
    assert info["mode"] == "p_nctf"
    assert info["curve_is_array"] is True
    assert info["success_default"] is False
    assert info["sample_index"] == 7


def test_installed_sim_node_starts_a_node_visible_from_another_process(
        fresh_install, tmp_path):
    exe = fresh_install / "ballscrew_sim" / "lib" / "ballscrew_sim" / "sim_node"
    with domain_id() as dom:
        env = ros_env(install=REPO_INSTALL, domain=dom, ros_home=tmp_path / "ros")
        with RosProcess([str(exe)], env, tmp_path / "sim_node.log", deadline_s=90) as sim:
            probe = run_peer(["wait-node", "ballscrew_sim", "--timeout", "30"], env,
                             timeout=40)
            assert probe.returncode == 0, (probe.stdout, probe.stderr, sim.output())
            assert json.loads(probe.stdout.strip().splitlines()[-1])["found"] == "ballscrew_sim"
            code = sim.stop()
        assert code == 0, f"sim_node did not stop cleanly on SIGINT: {sim.output()}"
        assert "[ballscrew_sim]: ballscrew_sim up" in sim.output()


def test_broken_interface_definition_fails_the_build_with_colcons_error(tmp_path):
    src = tmp_path / "src"
    shutil.copytree(WS_SRC / "nctf_msgs", src / "nctf_msgs")
    (src / "nctf_msgs" / "msg" / "Broken.msg").write_text(
        "float64 BadFieldName  # upper case is not a valid field name\n")
    result = colcon_build(src, tmp_path, ros_env(install=None), timeout=600)
    output = result.stdout + result.stderr
    assert result.returncode != 0, "a broken .msg must fail the build"
    assert "Broken" in output, output[-4000:]
    assert "Failed" in output and "nctf_msgs" in output, output[-4000:]
    # No silent partial install: nothing importable was installed for nctf_msgs.
    site = tmp_path / "install" / "nctf_msgs" / "lib" / "python3.11" / "site-packages"
    assert not (site / "nctf_msgs" / "msg" / "_stage_state.py").exists()
