"""The parameter YAMLs of nctf_bringup say exactly what the nodes declare.

config/stage_table1.yaml, controller.yaml and tuner.yaml are the nodes' defaults written
out (Table 1 for the stage), so loading them must change nothing and every parameter a
node declares must be in its file, with the same value and type. The node modules are
read with ast (no rclpy import in the test process).
"""

from __future__ import annotations

import ast
import math
import py_compile
from pathlib import Path

import pytest
import yaml
from ballscrew_sim.params import StageParams, flat_params

REPO = Path(__file__).resolve().parents[2]
SRC = REPO / "ros2_ws" / "src"
CONFIG = SRC / "nctf_bringup" / "config"


STREAMS_MODULE = SRC / "nctf_common" / "nctf_common" / "streams.py"


def _assignments(module: Path) -> dict[str, ast.expr]:
    """Top-level `NAME = value` (or annotated) of a module, by name."""
    out: dict[str, ast.expr] = {}
    for node in ast.parse(module.read_text()).body:
        targets = ([node.target] if isinstance(node, ast.AnnAssign) else
                   node.targets if isinstance(node, ast.Assign) else [])
        out.update({t.id: node.value for t in targets if isinstance(t, ast.Name)})
    return out


def declared_defaults(module: Path, table: str) -> dict[str, object]:
    """Name -> default of a node's parameter table `{name: (default, description, ...)}`.
    A default may be a literal or a constant of nctf_common.streams (STREAM_DEPTH)."""
    shared = _assignments(STREAMS_MODULE)

    def value(expr: ast.expr) -> object:
        if isinstance(expr, ast.Name):
            assert expr.id in shared, f"{module.name}: default {expr.id} not in streams.py"
            return ast.literal_eval(shared[expr.id])
        return ast.literal_eval(expr)

    tables = _assignments(module)
    assert table in tables, f"no {table} in {module}"
    node = tables[table]
    assert isinstance(node, ast.Dict)
    return {ast.literal_eval(k): value(v.elts[0])
            for k, v in zip(node.keys, node.values, strict=True)}


def yaml_params(name: str, node: str) -> dict[str, object]:
    doc = yaml.safe_load((CONFIG / name).read_text())
    assert list(doc) == [node], f"{name}: one section, for node {node}"

    def flat(d: dict, prefix: str = "") -> dict[str, object]:
        out: dict[str, object] = {}
        for k, v in d.items():
            if isinstance(v, dict):
                out.update(flat(v, f"{prefix}{k}."))
            else:
                out[f"{prefix}{k}"] = v
        return out

    return flat(doc[node]["ros__parameters"])


def assert_same(file_values: dict, declared: dict) -> None:
    assert sorted(file_values) == sorted(declared)
    for name, default in declared.items():
        value = file_values[name]
        assert type(value) is type(default), f"{name}: {value!r} vs declared {default!r}"
        if isinstance(default, float):
            assert math.isclose(value, default, rel_tol=1e-12, abs_tol=0.0), name
        else:
            assert value == default, name


def test_stage_yaml_is_table1_and_every_simulator_default():
    declared = {**declared_defaults(SRC / "ballscrew_sim" / "ballscrew_sim" / "node_params.py",
                                    "NODE_PARAMS"),
                **flat_params(StageParams())}
    values = yaml_params("stage_table1.yaml", "ballscrew_sim")
    assert_same(values, declared)
    # Table 1 of the paper, in SI.
    assert values["km_nm_per_a"] == 0.172 and values["table_mass_kg"] == 3.57
    assert values["inertia_kgm2"] == 1.81e-4 and values["nut_stiffness_n_per_m"] == 8.3e5
    assert values["friction.coulomb_nm"] == 0.046 and values["sample_period_s"] == 2e-4


@pytest.mark.parametrize(("file", "node", "module"), [
    ("controller.yaml", "nctf_controller", "controller_params.py"),
    ("tuner.yaml", "nctf_tuner", "tuner_node.py"),
])
def test_controller_and_tuner_yaml_are_their_node_defaults(file, node, module):
    declared = declared_defaults(SRC / "nctf_controller" / "nctf_controller" / module, "PARAMS")
    assert_same(yaml_params(file, node), declared)


def test_launch_file_compiles_and_names_the_config_files(tmp_path):
    launch = SRC / "nctf_bringup" / "launch" / "stage.launch.py"
    py_compile.compile(str(launch), cfile=str(tmp_path / "x.pyc"), doraise=True)
    text = launch.read_text()
    for name in ("stage_table1.yaml", "controller.yaml", "tuner.yaml"):
        assert name in text and (CONFIG / name).is_file()
