"""The parts of the simulated surgeon on their own (the whole surgeon in closed loop: test_simulated.py)."""

from __future__ import annotations

import numpy as np

from cosurgeon.operators.simulated import SimulatedSurgeon, SurgeonParams
from cosurgeon.operators.surgeon.grasp import Grasp
from cosurgeon.operators.surgeon.perception import Scene, near_target
from cosurgeon.operators.surgeon.stats import SurgeonStats


def scene(tip: tuple[float, float, float], grasped: bool = False, block_xy: tuple[float, float] = (0.0, 0.0)) -> Scene:
    z = np.zeros(3)
    return Scene(
        tip=np.array(tip),
        yaw=0.0,
        jaw=0.7,
        block=np.array([*block_xy, 0.0]),
        tab=z,
        tab_seen=z,
        goal_seen=np.array([0.05, 0.0, 0.0]),
        grasped=grasped,
        yaw_goal=0.0,
        tip_above_hole=0.0,
        on_goal=False,
    )


def test_near_target_is_the_tool_to_the_tab_or_the_block_to_the_peg() -> None:
    d = 0.02
    assert near_target(scene((0.01, 0.0, 0.0)), "approach", d)
    assert not near_target(scene((0.03, 0.0, 0.0)), "approach", d)
    assert near_target(scene((0.03, 0.0, 0.0)), "retreat", d)  # at the end of the trial
    # Holding: the block's horizontal distance to the perceived peg, whatever the tip's height.
    assert near_target(scene((0.0, 0.0, 0.5), grasped=True, block_xy=(0.04, 0.0)), "transfer", d)
    assert not near_target(scene((0.04, 0.0, 0.0), grasped=True, block_xy=(0.0, 0.0)), "transfer", d)


def test_jaws_close_after_a_reaction_time_and_the_hesitation() -> None:
    p = SurgeonParams(reaction_time=0.25, hesitation=0.5)
    grasp = Grasp(p)
    grasp.reset(SurgeonStats())
    assert not grasp.jaw_closed(True, "grasp", 1.0, 0.7, 1.7)
    assert grasp.jaw_closed(True, "grasp", 1.0, 0.7, 1.75)
    assert grasp.jaw_closed(True, "release", 1.0, 0.7, 1.7) and not grasp.jaw_closed(True, "release", 1.0, 0.7, 1.75)
    assert grasp.jaw_closed(False, "approach", 0.0, 0.1, 1.0)  # hands off: as the jaws are seen
    grasp.missed()
    assert grasp.retries_in_place()
    grasp.missed()
    assert not grasp.retries_in_place()  # two missed grasps in a row: it backs off first
    grasp.lifted()
    assert grasp.retries_in_place()


def test_reset_gives_every_part_fresh_state_and_one_stats() -> None:
    s = SimulatedSurgeon()
    parts = (s.vision, s.planner, s.servo, s.pedal, s.supervisor, s.grasp)
    before = [p.state for p in parts]
    s.reset(seed=1)
    assert all(p.state is not b for p, b in zip(parts, before, strict=True))
    assert all(p.stats is s.stats for p in (s.planner, s.servo, s.pedal, s.supervisor, s.grasp, s.clutch))
