"""The inferred scene (no tracker): a state machine fed tip positions and jaw angles, without ROS."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cosurgeon.errors import ConfigError, StartStateError
from cosurgeon.robots.scene import InferredScene, InferredSceneConfig, seeded_start, tab_offset
from cosurgeon.sim.scene import SceneLayout, peg_positions

OPEN, CLOSED = math.radians(40.0), math.radians(-10.0)
LAYOUT = SceneLayout()
PEGS = peg_positions(LAYOUT)


def _over(peg: int, height: float = 0.03) -> np.ndarray:
    """A tip position that holds the block's hole over ``peg`` (the block hangs as it was grasped)."""
    p = PEGS[peg].copy()
    p[2] = height
    return p


def _grasp(scene: InferredScene, t: float = 1.0) -> list[dict]:
    tab = scene.grasp_point
    scene.update(tab, 0.0, OPEN, t - 0.02)
    return scene.update(tab, 0.0, CLOSED, t)


def test_the_block_starts_on_the_start_peg_with_its_tab_where_the_simulator_has_it() -> None:
    s = InferredScene("far")
    sc = s.scene()
    assert sc["block_location"] == f"peg{LAYOUT.start_peg}" and not sc["grasped"] and not sc["success"]
    start = PEGS[LAYOUT.start_peg]
    assert np.allclose(sc["block_pos"], start + [0, 0, LAYOUT.block_half_height])
    assert np.allclose(sc["grasp_point"], np.asarray(sc["block_pos"]) + tab_offset(LAYOUT))
    assert np.allclose(sc["goal_pos"], [*PEGS[LAYOUT.far_peg][:2], LAYOUT.peg_height])
    assert sc["stage"] == "approach"


def test_the_simulators_grasp_tab_matches() -> None:
    from cosurgeon.sim.peg_transfer import PegTransferSim

    sim = PegTransferSim()
    sim.reset(tip_pos=[0.0, 0.0, 0.05])
    assert np.allclose(InferredScene("far").grasp_point, sim.grasp_point(), atol=1e-6)
    assert np.allclose(InferredScene("far").block_pos, sim.block_position(), atol=2e-4)


def test_jaws_closing_at_the_tab_grasp_it_and_far_from_it_grasp_nothing() -> None:
    s = InferredScene("far")
    far = s.grasp_point + [0.03, 0.0, 0.0]
    s.update(far, 0.0, OPEN, 0.0)
    assert s.update(far, 0.0, CLOSED, 0.1) == [] and not s.grasped
    s.update(far, 0.0, OPEN, 0.2)
    events = _grasp(s, 1.0)
    assert [e["kind"] for e in events] == ["grasp"] and events[0]["time"] == 1.0 and events[0]["source"] == "inferred"
    assert s.grasped and s.scene()["block_location"] == "held" and s.scene()["stage"] in ("transfer", "place")


def test_a_jaw_closed_from_the_start_grasps_nothing_until_it_opens_and_closes() -> None:
    s = InferredScene("far")
    tab = s.grasp_point
    assert s.update(tab, 0.0, CLOSED, 0.0) == [] and not s.grasped  # no closing seen
    s.update(tab, 0.0, OPEN, 0.1)
    assert [e["kind"] for e in s.update(tab, 0.0, CLOSED, 0.2)] == ["grasp"]


def test_the_jaw_hysteresis_keeps_the_state_between_the_thresholds() -> None:
    s = InferredScene("far")
    tab = s.grasp_point
    s.update(tab, 0.0, OPEN, 0.0)
    s.update(tab, 0.0, math.radians(28.0), 0.1)  # between 25 and 32 deg: still open
    assert not s.grasped
    s.update(tab, 0.0, math.radians(18.0), 0.2)  # the simulator's holding angle on the tab: closed
    assert s.grasped
    s.update(tab, 0.0, math.radians(28.0), 0.3)
    assert s.grasped
    s.update(tab, 0.0, math.nan, 0.4)  # no reading: as before
    assert s.grasped


def test_a_held_block_moves_and_turns_with_the_tool() -> None:
    s = InferredScene("far")
    _grasp(s)
    tip0, block0 = s.tip.copy(), s.block_pos.copy()
    s.update(tip0 + [0.01, 0.02, 0.03], 0.0, CLOSED, 1.1)
    assert np.allclose(s.block_pos - block0, [0.01, 0.02, 0.03])
    s.update(tip0, math.pi / 2, CLOSED, 1.2)
    off = block0 - tip0
    assert np.allclose(s.block_pos - tip0, [-off[1], off[0], off[2]])
    assert math.isclose(s.block_yaw, math.pi / 2)


def _carry_to(s: InferredScene, peg: int, t: float) -> None:
    """Move the held block's centre over ``peg``."""
    off = s.block_pos - s.tip
    s.update(_over(peg) - [off[0], off[1], 0.0], 0.0, CLOSED, t)


def test_released_over_the_goal_peg_is_a_placement_and_a_success() -> None:
    s = InferredScene("far")
    _grasp(s)
    _carry_to(s, LAYOUT.far_peg, 2.0)
    assert not s.success and s.stage == "place"
    events = s.update(s.tip, 0.0, OPEN, 3.0)
    assert [e["kind"] for e in events] == ["release"]
    sc = s.scene()
    assert sc["success"] and sc["block_location"] == f"peg{LAYOUT.far_peg}" and sc["stage"] == "place"
    assert np.allclose(sc["block_pos"][:2], PEGS[LAYOUT.far_peg][:2])


def test_released_elsewhere_is_a_drop_and_the_block_can_be_grasped_again_where_it_fell() -> None:
    s = InferredScene("close")
    _grasp(s)
    s.update(s.tip + [0.0, 0.03, 0.0], 0.0, CLOSED, 2.0)
    events = s.update(s.tip, 0.0, OPEN, 2.5)
    assert [e["kind"] for e in events] == ["release", "drop"] and events[1]["from"] == "held"
    assert s.location == "board" and math.isclose(s.block_pos[2], LAYOUT.block_half_height)
    assert [e["kind"] for e in _grasp(s, 4.0)] == ["grasp"]


def test_released_off_the_board_is_off_board() -> None:
    s = InferredScene("far")
    _grasp(s)
    s.update(s.tip + [0.0, -0.2, 0.0], 0.0, CLOSED, 2.0)
    assert [e["kind"] for e in s.update(s.tip, 0.0, OPEN, 2.1)] == ["release", "off_board"]
    assert s.location == "off_board"
    assert _grasp(s, 3.0) == []  # gone


def test_released_over_another_peg_lands_on_it_without_a_failure() -> None:
    s = InferredScene("far")
    _grasp(s)
    _carry_to(s, LAYOUT.close_peg, 2.0)
    assert [e["kind"] for e in s.update(s.tip, 0.0, OPEN, 2.1)] == ["release"]
    assert s.location == f"peg{LAYOUT.close_peg}" and not s.success


def test_the_experimenter_marks_failures_and_a_drop_frees_the_block() -> None:
    s = InferredScene("far")
    _grasp(s)
    s.mark("collision", 1.5)
    assert s.grasped
    s.mark("drop", 1.7)
    assert not s.grasped and s.location == "board"
    kinds = [(e["kind"], e["source"]) for e in s.take_events()]
    assert kinds == [("grasp", "inferred"), ("collision", "experimenter"), ("drop", "experimenter")]
    with pytest.raises(ConfigError, match="unknown mark"):
        s.mark("sneeze", 2.0)


def test_a_placement_waits_for_the_experimenter_and_can_be_overruled() -> None:
    s = InferredScene("far", config=InferredSceneConfig(confirm_placement=True))
    _grasp(s)
    _carry_to(s, LAYOUT.far_peg, 2.0)
    s.update(s.tip, 0.0, OPEN, 2.1)
    assert s.pending and not s.success and s.scene()["pending"]
    s.confirm(False, 3.0)  # not on the peg after all
    assert not s.pending and not s.success and s.location == "board"
    s.confirm(True, 4.0)  # the experimenter saw it placed
    assert s.success and s.location == f"peg{LAYOUT.far_peg}"
    outcomes = [e.get("placed") for e in s.take_events() if e["kind"] == "outcome"]
    assert outcomes == [False, True]


def test_a_new_trial_puts_the_block_back() -> None:
    s = InferredScene("far")
    _grasp(s)
    s.reset()
    assert s.location == f"peg{LAYOUT.start_peg}" and not s.grasped and s.take_events() == []
    s.reset(block_peg=5, block_yaw=0.3)
    assert s.location == "peg5" and math.isclose(s.block_yaw, 0.3)
    with pytest.raises(StartStateError):
        s.reset(block_peg=12)


def test_bad_thresholds_are_refused() -> None:
    with pytest.raises(ConfigError):
        InferredSceneConfig(grasp_radius=0.0)
    with pytest.raises(ConfigError, match="hysteresis"):
        InferredSceneConfig(jaw_closed_below=0.6, jaw_open_above=0.5)
    with pytest.raises(ConfigError):
        InferredScene("middle")


def test_a_seeded_start_is_the_environments() -> None:
    from cosurgeon.envs.peg_transfer import PegTransferEnv

    env = PegTransferEnv(target="far", obstacle="physical")
    env.reset(seed=7)
    tip, yaw = seeded_start(7, "far", "physical")
    assert np.allclose(tip, env.sim.tip_position()) and math.isclose(yaw, env.sim.tip_yaw())
