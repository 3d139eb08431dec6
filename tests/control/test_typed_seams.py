"""The typed seams of shared control: the modes and trial statuses (one Literal each), and Policy.stateless."""

from __future__ import annotations

import typing

import numpy as np
import pytest

from cosurgeon.agents import Policy
from cosurgeon.control.controller import SharedControlConfig, SharedController
from cosurgeon.control.modes import MODES, Mode, as_mode
from cosurgeon.errors import ConfigError
from cosurgeon.operators.base import IdleOperator
from cosurgeon.trial.log import TRIAL_STATUSES, TrialResult, TrialStatus
from cosurgeon.trial.loop import run_trial
from cosurgeon.trial.planner import RolloutPlanner

KW = {"target": "far", "obstacle": "none", "control_dt": 0.02, "max_speed": 0.05}


class Counter:
    """Moves right, and counts its act() calls: its own state, unless it says it has none."""

    def __init__(self, stateless: bool) -> None:
        self.stateless, self.calls = stateless, 0

    def reset(self) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        self.calls += 1
        return np.array([1.0, 0.0, 0.0, 0.0, 1.0], dtype=np.float32)


def test_the_modes_are_their_literal_type() -> None:
    assert MODES == typing.get_args(Mode) == ("sup", "seg-s", "seg-a", "fc")
    assert [as_mode(m) for m in MODES] == list(MODES)
    message = "unknown mode 'shared'; use one of sup, seg-s, seg-a, fc"
    for make in (
        lambda: as_mode("shared"),
        lambda: SharedController("shared"),
        lambda: run_trial(IdleOperator(), None, "shared"),
    ):
        with pytest.raises(ConfigError) as err:
            make()
        assert str(err.value) == message


def test_the_statuses_are_their_literal_type_and_all_documented() -> None:
    assert TRIAL_STATUSES == typing.get_args(TrialStatus) == ("success", "timeout", "aborted")
    assert typing.get_type_hints(TrialResult)["status"] == TrialStatus
    assert typing.get_type_hints(TrialResult)["mode"] == Mode
    doc = TrialResult.__doc__ or ""
    assert all(f'``"{s}"``' in doc for s in TRIAL_STATUSES) and "failed" not in TRIAL_STATUSES


def test_a_trial_ends_with_a_documented_status() -> None:
    r = run_trial(IdleOperator(), None, "fc", "far", seed=0, config=SharedControlConfig(time_limit=0.2))
    assert r.status == "timeout" and r.status in TRIAL_STATUSES and r.mode == "fc"


def test_policy_declares_stateless() -> None:
    assert isinstance(Counter(True), Policy)

    class NoDeclaration:
        def reset(self) -> None:
            pass

        def act(self, obs: np.ndarray) -> np.ndarray:
            return np.zeros(5, dtype=np.float32)

    assert not isinstance(NoDeclaration(), Policy)


@pytest.mark.parametrize("stateless", [True, False])
def test_the_planner_copies_only_an_agent_with_state(stateless: bool) -> None:
    agent = Counter(stateless)
    planner = RolloutPlanner(KW, agent)
    try:
        planner.clone.reset(seed=0)
        planner.plan(planner.clone.sim.get_state(), planner.clone.observation())
    finally:
        planner.close()
    steps = len(planner.points) - 1
    assert steps > 0 and planner.points[-1][0] > planner.points[0][0]  # the rollout followed the agent
    # A stateless agent is rolled out as it is; one with state is deep-copied, and the live one is left alone.
    assert agent.calls == (steps if stateless else 0)
