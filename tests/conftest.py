"""Fixtures the test groups share (helpers that are not fixtures are modules beside this
one: graph_helpers, fault_helpers, ros_peers, ...; tests/ is on pytest's pythonpath)."""

from __future__ import annotations

import pytest
from graph_helpers import REPO_INSTALL, domain_id, ros_env


@pytest.fixture(scope="module")
def graph_env(tmp_path_factory):
    """The workspace install's ROS 2 environment on a ROS_DOMAIN_ID held for the module
    (its tests start processes in it and stop them by PID)."""
    for pkg in ("nctf_msgs", "nctf_bringup"):
        if not (REPO_INSTALL / pkg).is_dir():
            pytest.fail(f"{REPO_INSTALL} has no {pkg}: run ./scripts/setup.sh first")
    with domain_id() as dom:
        yield ros_env(install=REPO_INSTALL, domain=dom, ros_home=tmp_path_factory.mktemp("ros"))
