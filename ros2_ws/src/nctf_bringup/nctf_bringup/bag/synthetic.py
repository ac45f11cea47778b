"""Synthetic bags: every project type and a marked step run, as the recorder writes
them (the bag tests' input, and the message mix of the bag benchmarks).

Messages are the generated nctf_msgs classes serialized with rclpy.serialization (no
rclpy.init, no DDS), written with nctf_bringup.bag.writer.BagWriter.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import yaml

from .metadata import qos_profile
from .recording import DEFAULT_TOPICS
from .writer import BagWriter, ClosedBag

T = 0.2e-3
Q = 1.24e-9
TOPICS = {
    "/stage/state": "nctf_msgs/msg/StageState",
    "/stage/truth": "nctf_msgs/msg/StageTruth",
    "/stage/current_command": "nctf_msgs/msg/CurrentCommand",
    "/controller/state": "nctf_msgs/msg/ControllerState",
    "/reference": "nctf_msgs/msg/PositionReference",
    "/stage/timing": "nctf_msgs/msg/TimingStats",
    "/clock": "rosgraph_msgs/msg/Clock",
    "/tuner/progress": "nctf_msgs/msg/Progress",
    "/experiment_markers": "nctf_msgs/msg/ExperimentMarker",
}


STEP_X0_M, STEP_HEIGHT_M, STEP_BAND_M = 10e-3, 1e-6, 10e-9
"""The synthetic step run: from 10 mm up 1 um, settled within +/-10 nm."""


def stamp(t, idx: int) -> None:
    """A builtin_interfaces/Time set to sample idx's stage time (idx * 0.2 ms)."""
    t.sec, t.nanosec = divmod(idx * 200_000, 1_000_000_000)


def step_parameters(start_index: int, n_samples: int) -> dict:
    """The step run's parameters_yaml, as the tuner marks a run."""
    return {"start_index": start_index, "n_samples": n_samples, "height_m": STEP_HEIGHT_M,
            "x0_m": STEP_X0_M, "target_m": STEP_X0_M + STEP_HEIGHT_M, "band_m": STEP_BAND_M,
            "mode": "nctf", "kp_a_s_per_m": 1800.0, "ki_a_per_m": 2.0e5, "antiwindup": True}


def step_signal(n: int, x0: float, h: float, seed: int = 2) -> np.ndarray:
    """Underdamped second-order step from x0 by h (m), with 2 nm of noise (`seed`),
    quantised to the laser's Q."""
    t = np.arange(n) * T
    wn, z = 2 * np.pi * 40.0, 0.5
    wd = wn * np.sqrt(1 - z * z)
    y = 1 - np.exp(-z * wn * t) * (np.cos(wd * t) + z / np.sqrt(1 - z * z) * np.sin(wd * t))
    noise = np.random.default_rng(seed).normal(0.0, 2e-9, n)
    return np.round((x0 + h * y + noise) / Q) * Q


def write_step_bag(folder: Path, n: int = 3000, first_index: int = 500,
                   skip_topics: tuple[str, ...] = (), chunk_size: int = 64 * 1024
                   ) -> tuple[ClosedBag, dict]:
    """A bag of one marked step run with the tuner's live metrics in result_yaml.

    Returns the closed bag and a dict with what was written: per-topic counts, the
    CDR payloads of /stage/state in order, the live metrics and the run's parameters.
    """
    from nctf_controller.metrics import step_metrics
    from nctf_msgs.msg import (
        ControllerState,
        CurrentCommand,
        ExperimentMarker,
        PositionReference,
        Progress,
        StageState,
        StageTruth,
        TimingStats,
    )
    from rclpy.serialization import serialize_message
    from rosgraph_msgs.msg import Clock

    x0, h, band = STEP_X0_M, STEP_HEIGHT_M, STEP_BAND_M
    lead = 100
    run_n = n - 2 * lead
    x = np.full(n, x0)
    x[lead:lead + run_n] = step_signal(run_n, x0, h)
    x[lead + run_n:] = x[lead + run_n - 1]
    run = x[lead:lead + run_n]
    saturated = np.arange(lead, lead + run_n) % 11 == 0  # as the StageStates below say
    live = dataclasses.asdict(step_metrics(np.arange(run_n) * T, run, run[0], run[0] + h,
                                           band_m=band, saturated=saturated))
    live = json.loads(json.dumps(live))  # tuples become lists, as through YAML
    params = step_parameters(first_index + lead, run_n)
    written: dict = {"counts": dict.fromkeys(TOPICS, 0), "state_cdr": [], "live": live,
                     "params": params}
    with BagWriter(folder, chunk_size=chunk_size) as w:
        ids = {}
        for name, typ in TOPICS.items():
            if name in skip_topics:
                continue
            qos = [qos_profile(durability="transient_local", depth=100)] \
                if name == "/experiment_markers" else None
            ids[name] = w.add_topic(name, typ, qos,
                                    stamped=DEFAULT_TOPICS[name].sim_stamped)

        def put(topic: str, msg) -> None:
            if topic in ids:
                data = serialize_message(msg)
                w.write(ids[topic], data)
                written["counts"][topic] += 1
                if topic == "/stage/state":
                    written["state_cdr"].append(data)

        def marker(phase: str, idx: int) -> None:
            m = ExperimentMarker(experiment="step", run_id="step-1", phase=phase,
                                 parameters_yaml=yaml.safe_dump(params),
                                 result_yaml=yaml.safe_dump(live) if phase == "stop" else "",
                                 success=phase == "stop")
            stamp(m.header.stamp, idx)
            put("/experiment_markers", m)

        for k in range(n):
            idx = first_index + k
            ref = x0 + h if k >= lead else x0
            if k == lead:
                r = PositionReference(position_m=x0 + h)
                stamp(r.header.stamp, idx)
                put("/reference", r)
                marker("start", idx)
                p = Progress(experiment="step", message="running", fraction=0.0)
                p.header.stamp.sec = 1_700_000_000  # wall time, as the tuner stamps it
                put("/tuner/progress", p)
            s = StageState(sample_index=idx, position_m=float(x[k]), encoder_count=k,
                           current_a=0.01 * (k % 7), amplifier_saturated=k % 11 == 0)
            tr = StageTruth(sample_index=idx, table_position_m=float(x[k]))
            c = CurrentCommand(sample_index=idx, current_a=0.02 * (k % 5))
            cs = ControllerState(sample_index=idx, mode="nctf", reference_m=ref,
                                 position_m=float(x[k]), error_m=ref - float(x[k]),
                                 command_a=c.current_a)
            for m in (s, tr, c, cs):
                stamp(m.header.stamp, idx)
            put("/stage/state", s)
            put("/stage/truth", tr)
            put("/stage/current_command", c)
            put("/controller/state", cs)
            if idx % 5 == 0:
                clk = Clock()
                stamp(clk.clock, idx)
                put("/clock", clk)
            if idx % 500 == 0:
                ts = TimingStats(time_mode="lockstep", samples=idx)
                stamp(ts.header.stamp, idx)
                put("/stage/timing", ts)
            if k == lead + run_n - 1:
                marker("stop", idx)
    return w.close(), written
