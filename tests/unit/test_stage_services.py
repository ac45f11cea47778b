"""What the simulator's services do to the stage, without ROS
(ballscrew_sim.stage_services): a held lockstep stage runs only when released or sent
to a target, a waiting sample is published again exactly when the stage runs on, and a
failed plant or the realtime mode refuses what it cannot do, with the reason."""

from __future__ import annotations

from ballscrew_sim.params import StageParams, flat_params
from ballscrew_sim.stage_core import StageCore
from ballscrew_sim.stage_services import StageServices

TABLE1 = flat_params(StageParams())


def services(lockstep: bool = True) -> StageServices:
    core = StageCore(lambda: TABLE1, seed=1, warm_up_energy_j=300.0, condition="cold",
                     initial_position_m=10e-3)
    return StageServices(core, lockstep)


def test_a_held_reset_publishes_nothing_until_released():
    s = services()
    held = s.reset(20e-3, False, hold=True)
    assert held.success and not held.publish and s.hold.held
    assert held.message == f"stage at rest at 20.000000 mm, sample {s.core.k}"
    released = s.release()
    assert released.success and released.publish and not s.hold.held
    again = s.release()
    assert again == (True, "not held", False)  # nothing waits: nothing to publish
    running = s.reset(20e-3, False, hold=False)
    assert running.publish  # the stage runs on from the fresh sample


def test_run_until_runs_to_its_target_and_a_repeat_there_is_a_no_op():
    s = services()
    s.reset(10e-3, False, hold=True)
    k = s.core.k
    go = s.run_until(k + 50)
    assert go.success and go.publish and go.message == f"running from sample {k} to {k + 50}"
    for _ in range(50):
        assert s.hold.takes(s.core.k, s.core.k)
        s.core.advance(0.0)
        s.hold.stepped(s.core.k)
    assert s.hold.held and s.core.k == k + 50
    there = s.run_until(k + 50)
    assert there == (True, f"at sample {k + 50}, not before {k + 50}", False)


def test_realtime_needs_no_publishing_and_refuses_run_until():
    s = services(lockstep=False)
    assert not s.reset(10e-3, False, hold=True).publish and not s.hold.held
    refused = s.run_until(s.core.k + 10)
    assert not refused.success and "time_mode is realtime" in refused.message


def test_a_failed_plant_refuses_to_run_on_until_a_reset():
    s = services()
    s.reset(10e-3, False, hold=True)
    s.core.failed = "the plant failed at sample 3: overflow"
    for answer in (s.release(), s.run_until(s.core.k + 10)):
        assert not answer.success and "the plant failed at sample 3" in answer.message
        assert not answer.publish
    assert s.reset(10e-3, False, hold=False).success and not s.core.failed
    assert s.release().success


def test_friction_answers_its_values_or_the_reason_it_was_refused():
    s = services()
    answer, params = s.set_friction("warm", None)
    assert answer.success and answer.publish and params is not None
    assert f"Tfmax {params.friction.coulomb_nm} N m" in answer.message
    assert answer.message.endswith("; held")  # warm already: its friction stays
    assert s.set_friction("cold", None)[0].message.endswith("; warms up as it runs")
    refused, none = s.set_friction("lukewarm", None)
    assert not refused.success and none is None and refused.message
    assert s.core.condition == "cold"  # the refusal changed nothing
