"""The stage's drive logic without ROS: which current each sample applies, and what
stage/timing counts about the commands.

The simulator node wires these to its topics; the tests drive them directly.

- RealtimeDrive: the 5 kHz wall-clock mode. Tick j applies the command answering
  sample j-1 (one sample of computation delay) and holds it (zero-order hold) while no
  newer one comes; a command answering one of the last `watchdog_samples` samples is
  fresh, an older one (delivered late, e.g. by a controller that has died since) neither
  feeds the watchdog nor drives the motor; after `watchdog_samples` ticks without a fresh
  command the current is 0 A.
- LockstepHold: the lockstep mode's hold. Sample k waits for the command answering k;
  stage/reset with hold, stage/release and stage/run_until decide whether and how far
  the stage may run.
- CommandStats: late, missing, watchdog and refused commands and the command latency.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

RESUMED_AFTER_TICKS = 5000
"""Realtime: a command stream back after this many ticks (1 s) without is reported."""


@dataclass
class CommandStats:
    """What stage/timing reports about the commands since the node started."""

    late: int = 0
    """Realtime: commands that came after the tick that should have applied them."""
    missing: int = 0
    """Ticks without the command they should apply (realtime), or lockstep waits longer
    than `lockstep_resend_s`."""
    watchdog: int = 0
    """Realtime watchdog trips."""
    bad: int = 0
    """Non-finite currents refused (0 A applied instead)."""
    latency_sum_s: float = 0.0
    latency_max_s: float = 0.0
    latency_n: int = 0
    rate_mark: tuple[float, int] = (0.0, 0)
    """(wall time s, sample index) of the last report: the real-time factor since it."""

    def add_latency(self, latency_s: float) -> None:
        """A command taken `latency_s` after its sample was published."""
        self.latency_sum_s += latency_s
        self.latency_n += 1
        self.latency_max_s = max(self.latency_max_s, latency_s)

    @property
    def mean_latency_s(self) -> float:
        return self.latency_sum_s / self.latency_n if self.latency_n else 0.0

    def timing_fields(self, k: int, wall_s: float, sample_period_s: float
                      ) -> dict[str, int | float]:
        """The fields of a stage/timing message (nctf_msgs/TimingStats) at sample k and
        wall time wall_s: the counts, and the stage time run per wall second since the
        last report (the real-time factor)."""
        wall0, k0 = self.rate_mark
        self.rate_mark = (wall_s, k)
        dt = wall_s - wall0
        return {"samples": k, "late_commands": self.late, "missing_commands": self.missing,
                "watchdog_trips": self.watchdog, "max_command_latency_s": self.latency_max_s,
                "mean_command_latency_s": self.mean_latency_s,
                "real_time_factor": (k - k0) * sample_period_s / dt if dt > 0 else 0.0}


class Tick(NamedTuple):
    """What one realtime tick applies, and what it has to report (a NamedTuple: made at
    every 5 kHz tick: 0.5 us against 1.1 us for a frozen dataclass, by timeit)."""

    current_a: float
    missing: bool
    """No command answering the previous sample was there."""
    stream: str = ""
    """"started" or "resumed" when fresh commands begin at this tick (the first ever, or
    after RESUMED_AFTER_TICKS without), else ""."""
    without_ticks: int = 0
    """With `stream`: the ticks that had no fresh command before this one."""
    tripped: bool = False
    """The watchdog set the current to 0 A at this tick."""


class RealtimeDrive:
    """The realtime mode's choice of current, tick by tick (see the module docstring)."""

    def __init__(self, watchdog_samples: int) -> None:
        self.watchdog_samples = watchdog_samples
        self.latest: tuple[int, float] | None = None
        """The newest command received: (sample it answers, current A)."""
        self.since_fresh = 0
        """Ticks since the last fresh command."""
        self.last_answering = -1
        """The sample the last fresh command answered (-1: none yet)."""
        self.taken_at_tick = -1
        """The tick (= the sample it made) that took that command."""
        self._current_a = 0.0

    def offer(self, answering: int, current_a: float, k: int) -> bool:
        """A command answering sample `answering` arrived while sample `k` is the newest
        published; False if it is late (tick k+1 applies the answer to k: an answer to
        an older sample has missed its tick)."""
        self.latest = (answering, current_a)
        return answering >= k

    def tick(self, k: int) -> Tick:
        """Tick k+1: the current that integrates from sample k to k+1."""
        cmd, limit, stream, without = self.latest, self.watchdog_samples, "", 0
        if cmd is not None and cmd[0] != self.last_answering and k - cmd[0] < limit:
            if self.last_answering < 0 or self.since_fresh >= RESUMED_AFTER_TICKS:
                stream = "resumed" if self.last_answering >= 0 else "started"
                without = self.since_fresh
            self.last_answering, self.since_fresh = cmd[0], 0
            self.taken_at_tick = k + 1
            self._current_a = cmd[1]
        else:
            self.since_fresh += 1
        tripped = self.since_fresh == limit
        current = 0.0 if self.since_fresh >= limit else self._current_a
        return Tick(current, cmd is None or cmd[0] != k, stream, without, tripped)

    def stream_text(self, tick: Tick) -> str:
        """The log line of a tick whose `stream` started or resumed."""
        return (f"commands {tick.stream}: answering sample {self.last_answering}, taken at "
                f"tick {self.taken_at_tick} after {tick.without_ticks} ticks without")

    def trip_text(self, k: int) -> str:
        """The log line of a watchdog trip at tick k+1."""
        return (f"watchdog: no command for {self.watchdog_samples} samples, current set to "
                f"0 A at tick {k + 1} (last command, answering sample "
                f"{self.last_answering}, taken at tick {self.taken_at_tick})")


class LockstepHold:
    """Lockstep: whether the stage may take the next command, and where it holds.

    Held, nothing is published and no command is taken (sim time stands still);
    `hold_at` set, the stage runs until that sample is published and holds there."""

    def __init__(self) -> None:
        self.held = False
        self.hold_at: int | None = None

    def takes(self, answering: int, k: int) -> bool:
        """A command answering `answering` drives the stage now: it answers the newest
        sample `k` and the stage is not held (else it is a duplicate, or stale)."""
        return not self.held and answering == k

    def stepped(self, k: int) -> None:
        """Sample `k` was published after a step: hold if it is the run's last."""
        if self.hold_at is not None and k >= self.hold_at:
            self.held, self.hold_at = True, None

    def reset(self, hold: bool) -> None:
        """stage/reset: held from now on if asked, any run_until target forgotten."""
        self.held, self.hold_at = hold, None

    def release(self) -> bool:
        """stage/release: run on without a target; True if it was held."""
        was, self.held, self.hold_at = self.held, False, None
        return was

    def run_until(self, until: int, k: int) -> bool | None:
        """stage/run_until: run to sample `until` and hold there. None if the stage is
        there already (nothing to run), else whether it was held (and must publish the
        waiting sample again to go on)."""
        if until <= k:
            return None
        self.hold_at = until
        was, self.held = self.held, False
        return was
