"""Issue 8: unsafe and random requests are refused with a reason; no node falls over.

One graph (simulator, controller, tuner, recorder) in lockstep on its own domain:
- unsafe tuner requests not covered by test_graph_tuning.py (a relative step past the
  travel range, an ultimate-gain search with no upper bound given, a negative current
  beyond the amplifier, a controller run at 7 A, a second experiment while one runs):
  refused with a reason, and the stage left idle (0 A, no fault);
- seeded fuzzing of every service request field and every node parameter with NaN,
  +/-inf, huge, negative, empty and long values: every node stays up and every refusal
  carries a message;
- discovery is per domain and on this host only; NCTF_DISCOVERY=loopback binds to
  127.0.0.1 only and uses no shared memory.
"""

from __future__ import annotations

import contextlib
import math
import random
import time

import pytest
from fault_helpers import (
    ControllerModes,
    StateWatch,
    designed_graph,
    open_loop_in_background,
)
from graph_helpers import Graph, dds_footprint, group_members
from nctf_bringup.client import GraphClient
from nctf_msgs.msg import ControllerState
from nctf_msgs.srv import (
    CheckStabilityLimit,
    DesignCompensators,
    FindUltimateGain,
    GetRun,
    LoadNct,
    ResetStage,
    RunFullTuning,
    RunOpenLoop,
    RunResolutionTest,
    RunStep,
    RunUntil,
    RunWarmUp,
    SetControllerMode,
    SetFrictionCondition,
    StartRecording,
    StartRun,
    StopRecording,
)
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import ListParameters, SetParameters
from std_srvs.srv import Trigger

pytestmark = pytest.mark.slow
SEED = 8


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    # the run_until test reads every stage/state sample; an NCT and compensators (no
    # full tuning: minutes), so that step requests get as far as their travel checks
    with designed_graph(tmp_path_factory.mktemp("g"),
                        ("sim", "controller", "tuner", "recorder")) as graph_and_client:
        yield graph_and_client


def _controller_state(client) -> ControllerState:
    got: list[ControllerState] = []
    sub = client.node.create_subscription(ControllerState, "controller/state", got.append,
                                          10)
    try:
        end = time.monotonic() + 10
        while not got and time.monotonic() < end:
            client.executor.spin_once(timeout_sec=0.05)
    finally:
        client.node.destroy_subscription(sub)
    assert got
    return got[-1]


def assert_idle_and_safe(g, client) -> None:
    assert all(g.alive().values()), g.alive()
    assert _controller_state(client).mode == "idle"
    watch = StateWatch(g.domain)
    try:
        watch.spin_until(lambda: len(watch.states) > 50, 20, "stage samples")
    finally:
        watch.close()
    last = watch.states[-1]
    assert last[2] == 0.0 and last[4] == "", f"stage not idle and safe: {last}"


@pytest.mark.parametrize(("srv", "name", "kwargs", "reason"), [
    (RunStep, "tuner/run_step", {"relative": True, "step_m": 0.2}, "target"),
    (RunStep, "tuner/run_step", {"relative": True, "step_m": -0.2}, "target"),
    # neither relative nor target_m: the unset target reads 0 m, the travel's end
    (RunStep, "tuner/run_step", {"step_m": 1e-5}, "target_m 0 m is the travel's lower end"),
    (FindUltimateGain, "tuner/find_ultimate_gain", {"kp_min_a_s_per_mm": 0.5}, "upper bound"),
    (RunOpenLoop, "tuner/run_open_loop", {"current_a": -6.5}, "current_a"),
    (RunOpenLoop, "tuner/run_open_loop", {"current_a": math.nan}, "current_a"),
    (StartRun, "controller/start_run",
     {"run_id": "x", "mode": "open_loop", "current_a": 7.0, "reference_index": [0],
      "reference_m": [5e-3], "n_samples": 10, "start_index": -1}, "current"),
])
def test_unsafe_requests_are_refused_with_a_reason_and_leave_the_stage_idle(
        graph, srv, name, kwargs, reason):
    g, client = graph
    res = client.call(srv, name, srv.Request(**kwargs), 60.0)
    assert not res.success
    assert reason in res.message, res.message
    assert_idle_and_safe(g, client)


def test_a_second_experiment_while_one_runs_is_refused_naming_the_first(graph):
    g, client = graph
    modes = ControllerModes(client)  # before the run: it lasts about 3 s
    th, out = open_loop_in_background(g.domain, record_s=3.0)
    try:
        res = client.call(RunStep, "tuner/run_step",
                          RunStep.Request(relative=True, step_m=1e-6), 30)
        assert not res.success
        assert "busy" in res.message and "run_open_loop" in res.message, res.message
        # the tuner arms its run after "started" (reset first: 250 ms once in CI, and a
        # run armed in between was taken and the experiment refused); wait for it to go
        modes.wait("open_loop")
        res = client.call(StartRun, "controller/start_run", StartRun.Request(
            run_id="intruder", mode="idle", reference_index=[0], reference_m=[5e-3],
            n_samples=10, start_index=-1), 30)
        assert not res.success and "another run" in res.message, res.message
    finally:
        modes.close()
        th.join(timeout=150)
    assert out["res"].success, out["res"].message
    assert_idle_and_safe(g, client)


def test_run_until_steps_a_held_stage_to_the_index_holds_there_and_a_repeat_does_nothing(
        graph):
    g, client = graph
    watch = StateWatch(g.domain)
    try:
        watch.spin_until(lambda: len(watch.states) > 10, 20, "stage samples")  # matched
        res = client.call(ResetStage, "stage/reset", ResetStage.Request(
            position_m=5e-3, hold=True), 30)
        assert res.success and res.held, res.message
        k0, until = res.sample_index, res.sample_index + 2000
        watch.spin(0.5)
        assert max(s[0] for s in watch.states) < k0, "a held stage published"
        r = client.call(RunUntil, "stage/run_until", RunUntil.Request(until_index=until), 30)
        assert r.success and r.sample_index == k0, r.message
        watch.spin_until(lambda: watch.states[-1][0] >= until, 30, f"sample {until}")
        watch.spin(1.0)
        assert max(s[0] for s in watch.states) == until, "the stage did not hold there"
        assert {s[0] for s in watch.states if s[0] >= k0} == set(range(k0, until + 1))
        again = client.call(RunUntil, "stage/run_until", RunUntil.Request(until_index=until))
        assert again.success and again.sample_index == until, again.message
        watch.spin(0.5)
        assert max(s[0] for s in watch.states) == until, "a repeat stepped the stage on"
    finally:
        client.call(Trigger, "stage/release", Trigger.Request(), 30)
        watch.close()
    assert_idle_and_safe(g, client)


# -- fuzzing ---------------------------------------------------------------------------
FLOATS = [math.nan, math.inf, -math.inf, 1e300, -1e300, -1.0, 1e9, -1e-9, 5e-324]
SERVICES = [
    (ResetStage, "stage/reset"), (Trigger, "stage/release"), (RunUntil, "stage/run_until"),
    (SetFrictionCondition, "stage/set_friction"), (SetControllerMode, "controller/set_mode"),
    (LoadNct, "controller/load_nct"), (StartRun, "controller/start_run"),
    (GetRun, "controller/get_run"), (StartRecording, "recorder/start"),
    (StopRecording, "recorder/stop"), (RunOpenLoop, "tuner/run_open_loop"),
    (FindUltimateGain, "tuner/find_ultimate_gain"),
    (DesignCompensators, "tuner/design_compensators"),
    (CheckStabilityLimit, "tuner/check_stability_limit"), (RunStep, "tuner/run_step"),
    (RunResolutionTest, "tuner/run_resolution_test"), (RunWarmUp, "tuner/run_warm_up"),
    (RunFullTuning, "tuner/run_full_tuning"),
]


def _value(rng: random.Random, t: str, tmp: str):
    """A random, mostly extreme value for a field of ROS IDL type t ('double',
    'sequence<uint64>', 'string', ...)."""
    if t.startswith("sequence<") or t.endswith("]"):
        inner = t[len("sequence<"):-1] if t.startswith("sequence<") else t[:t.index("[")]
        n = rng.choice([0, 1, 3, 5000])
        return [_value(rng, inner, tmp) for _ in range(n)]
    if t in ("double", "float"):
        return rng.choice(FLOATS)
    if t == "boolean":
        return rng.random() < 0.5
    if t.startswith("uint") or t in ("octet", "byte", "char"):
        bits = int("".join(c for c in t if c.isdigit()) or 8)
        return rng.choice([0, 2**bits - 1, 2**(bits - 1), 1])
    if t.startswith("int"):
        bits = int("".join(c for c in t if c.isdigit()) or 8)
        return rng.choice([-2**(bits - 1), 2**(bits - 1) - 1, -1, 0])
    if "string" in t:
        return rng.choice(["", "\u00e9\u4e2d\U0001f600", "x" * 5000, "..",
                           f"{tmp}/fuzz-bag-{rng.randrange(10**6)}", "nctf", "warm",
                           "tfmax_nan", "tfmax_-1"])
    raise AssertionError(f"no generator for {t}")


def _fuzz_request(rng: random.Random, srv, tmp: str):
    req = srv.Request()
    for field, t in srv.Request.get_fields_and_field_types().items():
        # a value the Python type refuses before it is sent: nothing to test
        with contextlib.suppress(AssertionError, ValueError, TypeError, OverflowError):
            setattr(req, field, _value(rng, t, tmp))
    return req


def test_fuzzed_service_requests_never_crash_a_node_and_refusals_say_why(graph, tmp_path):
    g, client = graph
    rng = random.Random(SEED)
    refused = answered = 0
    for round_ in range(6):
        for srv, name in SERVICES:
            req = _fuzz_request(rng, srv, str(tmp_path))
            try:
                res = client.call(srv, name, req, 60.0)
            except TimeoutError:
                res = None  # an accepted long experiment; the tuner refuses others: busy
            assert all(g.alive().values()), f"{name} round {round_} killed a node: {req}"
            if res is None:
                continue
            answered += 1
            if hasattr(res, "success") and not res.success:
                refused += 1
                assert res.message.strip(), f"{name} refused without a reason: {req}"
    print(f"fuzz: {answered} answered, {refused} refused with a reason")
    assert refused > answered // 2


def _param_values(rng: random.Random) -> list[ParameterValue]:
    out = [ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v) for v in FLOATS]
    out += [ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=v)
            for v in (-2**63, 2**63 - 1, -1, 0)]
    out += [ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=s)
            for s in ("", "x" * 3000, "realtime", "nan")]
    out += [ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=True),
            ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=[]),
            ParameterValue(type=ParameterType.PARAMETER_NOT_SET)]
    rng.shuffle(out)
    return out


SKIP_PARAMS = {"use_sim_time", "bag_dir", "results_dir", "record"}  # not the stage's safety


def test_fuzzed_parameters_never_crash_a_node_and_refusals_say_why(graph):
    g, client = graph
    rng = random.Random(SEED)
    n_set = n_refused = 0
    for node in ("ballscrew_sim", "nctf_controller", "nctf_tuner", "nctf_recorder"):
        names = client.call(ListParameters, f"/{node}/list_parameters",
                            ListParameters.Request(), 30).result.names
        for pname in names:
            if pname in SKIP_PARAMS or pname.startswith("qos_overrides"):
                continue
            for value in _param_values(rng)[:6]:
                res = client.call(SetParameters, f"/{node}/set_parameters",
                                  SetParameters.Request(parameters=[Parameter(
                                      name=pname, value=value)]), 30)
                r = res.results[0]
                n_set += 1
                if not r.successful:
                    n_refused += 1
                    assert r.reason.strip(), f"{node} {pname}={value} refused without reason"
            assert all(g.alive().values()), f"setting {node} {pname} killed a node"
    print(f"parameters: {n_set} set requests, {n_refused} refused with a reason")
    # the simulator still answers (accepted extreme values may make a reset refuse, with
    # a reason; they take effect at the next reset)
    res = client.call(ResetStage, "stage/reset", ResetStage.Request(position_m=10e-3), 30)
    assert res.success or res.message.strip(), res
    # and keeps running on them: a laser noise of 1e300 m once passed, and a draw a few
    # samples after this reset overflowed the count and killed the simulator
    time.sleep(2.0)
    assert all(g.alive().values())
    client.call(ListParameters, "/ballscrew_sim/list_parameters", ListParameters.Request(), 30)


def test_discovery_is_this_host_only_and_per_domain(graph):
    g, _ = graph
    assert g.env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == ("SUBNET" if g.discovery == "loopback"
                                                      else "LOCALHOST")
    other = GraphClient((g.domain + 1) % 102 or 1)
    try:
        cli = other.node.create_client(ResetStage, "stage/reset")
        assert not cli.wait_for_service(timeout_sec=3.0), "a graph seen from another domain"
    finally:
        other.close()


def test_loopback_discovery_binds_127_0_0_1_only_and_maps_no_shared_memory(tmp_path):
    """NCTF_DISCOVERY=loopback: every UDP socket of the node is bound to 127.0.0.1 and it
    maps no Fast DDS shared-memory file, so nothing from another host can reach it;
    rmw's LOCALHOST range (NCTF_DISCOVERY=localhost) binds 0.0.0.0 and uses shared
    memory."""
    footprints = {}
    for mode in ("loopback", "localhost"):
        with Graph("auto", nodes=("sim",), discovery=mode, run_dir=tmp_path / mode) as g:
            client = GraphClient(g.domain)
            try:  # a peer, so that the data path is set up too
                assert client.node.create_client(ResetStage, "stage/reset").wait_for_service(
                    timeout_sec=30.0), "the simulator not seen"
                footprints[mode] = dds_footprint(
                    [pid for p in g.procs for pid in group_members(p.pid)])
            finally:
                client.close()
    addresses, shm = footprints["loopback"]
    assert addresses == {"127.0.0.1"}, addresses
    assert shm == [], shm[:5]
    addresses, shm = footprints["localhost"]  # the check sees what it looks for
    assert "0.0.0.0" in addresses and shm, footprints["localhost"]
