"""What the simulator publishes, per sample and decimated: stage/state first (the
controller waits for it), then stage/truth, /clock and stage/timing, packed straight into
CDR bytes where they are per sample (nctf_common.cdr, shared with the controller)."""

from __future__ import annotations

import time

from builtin_interfaces.msg import Time
from nctf_common import cdr, intra_process
from nctf_common.qos import stream_qos
from nctf_common.timing import SAMPLE_PERIOD_S
from nctf_msgs.msg import StageState, StageTruth, TimingStats
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from .drive import CommandStats
from .stage_core import StageCore

CLOCK_DEPTH = 5000
"""/clock's history (5 s at 1 kHz): with depth 10 a recorder lagging 10 ms lost clocks."""


class StagePublishers:
    """The stage's four publishers and their decimation (the node's `*_every`
    parameters, set as attributes and read per sample)."""

    def __init__(self, node, stream_depth: int, time_mode: str) -> None:
        stream = stream_qos(stream_depth)
        self.state = intra_process.publisher(node, StageState, "stage/state", stream)
        self.truth = intra_process.publisher(node, StageTruth, "stage/truth", stream)
        self.clock = intra_process.publisher(
            node, Clock, "/clock",
            QoSProfile(depth=CLOCK_DEPTH, reliability=ReliabilityPolicy.RELIABLE))
        self.timing = intra_process.publisher(node, TimingStats, "stage/timing", 10)
        self.time_mode = time_mode
        self.publish_truth = True
        self.truth_every = self.clock_every = self.stats_every = 1
        self.sent_wall_s = time.perf_counter()
        """Wall time of the newest stage/state: a command's latency counts from it."""

    def sample(self, core: StageCore, stats: CommandStats) -> None:
        """Publish the core's sample; after a plant failure no stage/truth
        (StageCore.sample)."""
        k = core.k
        sec, nsec = cdr.sec_nsec(k * SAMPLE_PERIOD_S)
        s, values = core.sample()
        self.state.publish(cdr.stage_state(sec, nsec, k, *values, core.resets))
        self.sent_wall_s = time.perf_counter()
        if s is not None and self.publish_truth and k % self.truth_every == 0:
            self.truth.publish(cdr.stage_truth(sec, nsec, k, core.truth(s), core.condition))
        if k % self.clock_every == 0:
            self.clock.publish(Clock(clock=Time(sec=sec, nanosec=nsec)))
        if k % self.stats_every == 0:
            self.timing_report(k, stats)

    def timing_report(self, k: int, stats: CommandStats) -> None:
        """stage/timing at sample k: the command counts and the real-time factor."""
        m = TimingStats()
        sec, nsec = cdr.sec_nsec(k * SAMPLE_PERIOD_S)
        m.header.stamp = Time(sec=sec, nanosec=nsec)
        m.time_mode = self.time_mode
        for name, value in stats.timing_fields(k, time.perf_counter(),
                                               SAMPLE_PERIOD_S).items():
            setattr(m, name, value)
        self.timing.publish(m)
