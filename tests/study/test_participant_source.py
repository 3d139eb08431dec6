"""run_study takes its participants injected (a ParticipantSource, and how one trial runs), as run_person does."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from cosurgeon.control.controller import SharedControlConfig
from cosurgeon.errors import ConfigError
from cosurgeon.operators.base import HumanCommand, OperatorContext
from cosurgeon.operators.population import SurgeonPopulation
from cosurgeon.operators.simulated import SimulatedSurgeon, SurgeonFactory
from cosurgeon.study.protocol import get_protocol
from cosurgeon.study.runner import ParticipantSource, StudyRunConfig, SurgeonSource, run_study
from cosurgeon.study.storage import StudyDB
from cosurgeon.trial.log import TrialLog, TrialResult

CFG = SharedControlConfig(time_limit=20.0)


@dataclasses.dataclass(frozen=True)
class Speed:
    """A participant of the fake source: how long each of their trials takes [s]."""

    seconds: float


class Hand:
    """The fake participant's operator: it says who it is."""

    def __init__(self, who: Speed) -> None:
        self.who = who

    def connect(self) -> None:
        pass

    def disconnect(self) -> None:
        pass

    def reset(self, seed: int | None = None) -> None:
        pass

    def read(self, context: OperatorContext) -> HumanCommand:
        return HumanCommand(valid=False)


@dataclasses.dataclass(frozen=True)
class FakeSource:
    """Participant i takes 10 + i seconds per trial (picklable: module-level, frozen)."""

    def participants(self, study_seed: int, n: int) -> list[Speed]:
        return [Speed(10.0 + i) for i in range(n)]

    def operator(self, params: Any) -> Hand:
        return Hand(params)

    def describe(self) -> dict[str, Any]:
        return {"kind": "fake"}


def fake_trial(operator: Hand, agent: Any, mode: str, target: str, obstacle: str, **kw: Any) -> TrialResult:
    """Runs no simulation: the trial "takes" the operator's seconds and places the block."""
    t = operator.who.seconds
    zero = np.zeros(3)
    log = TrialLog([0.0], [zero], [zero], [zero], [0.0], [0.0], ["human"], ["human"], [False], [False], [0.0], [0.0])
    log.tip = [zero.astype(np.float32)]
    return TrialResult(mode, target, obstacle, kw["seed"], "success", t, [], 0, log)  # one tick of t seconds


def no_agent(cfg: SharedControlConfig) -> Any:
    return None


def _times(db_path: Path) -> dict[int, set[float]]:
    with StudyDB.open(db_path, create=False) as db:
        out: dict[int, set[float]] = {}
        for t in db.trials():
            out.setdefault(t["participant"], set()).add(t["completion_time"])
        return out


@pytest.mark.parametrize("workers", [1, 2])
def test_the_source_gives_the_participants_and_their_operators(tmp_path: Path, workers: int) -> None:
    db = tmp_path / "s.db"
    kw: dict[str, Any] = dict(source=FakeSource(), run_one=fake_trial, agent_alone=False, workers=workers)
    status = run_study(
        db, StudyRunConfig(get_protocol("dvrk"), 2, seed=1, make_agent=no_agent, shared_control=CFG, **kw)
    )
    assert status["complete"] and status["trials_completed"] == 26
    assert _times(db) == {0: {10.0}, 1: {11.0}}  # every trial ran with its own participant's operator
    with StudyDB.open(db, create=False) as s:
        assert [p["params"] for p in s.participants()] == [{"seconds": 10.0}, {"seconds": 11.0}]
        assert json.loads(s.meta()["config"])["surgeons"] == {"kind": "fake"}


def test_surgeon_source_is_the_documented_population() -> None:
    source = SurgeonSource()
    assert isinstance(source, ParticipantSource) and isinstance(FakeSource(), ParticipantSource)
    assert source.participants(4, 3) == SurgeonPopulation(4).sample(3)
    scaled = SurgeonSource(SurgeonFactory(scales=(("planning_time", 2.0),)))
    base, twice = source.participants(4, 2), scaled.participants(4, 2)
    assert [t.planning_time for t in twice] == pytest.approx([2.0 * b.planning_time for b in base])
    assert isinstance(scaled.operator(twice[0]), SimulatedSurgeon)
    assert scaled.describe()["scales"] == [["planning_time", 2.0]]


def test_surgeons_keyword_still_picks_the_factory(tmp_path: Path) -> None:
    factory = SurgeonFactory(overrides=(("gain_adaptation", 0.0),))
    seen: list[Any] = []

    def record(operator: SimulatedSurgeon, *args: Any, **kw: Any) -> TrialResult:
        seen.append(operator.params.gain_adaptation)
        return fake_trial(Hand(Speed(5.0)), *args, **kw)

    db = tmp_path / "s.db"
    run_study(
        db,
        StudyRunConfig(get_protocol("dvrk"), 1, 0, no_agent, CFG, surgeons=factory, run_one=record, agent_alone=False),
    )
    assert len(seen) == 13 and set(seen) == {0.0}
    with StudyDB.open(db, create=False) as s:
        assert json.loads(s.meta()["config"])["surgeons"]["overrides"] == [["gain_adaptation", 0.0]]
        assert s.participants()[0]["params"]["gain_adaptation"] == 0.0


def test_a_source_is_checked(tmp_path: Path) -> None:
    args = (get_protocol("dvrk"), 2, 0, no_agent, CFG)
    with pytest.raises(ConfigError, match="not both"):
        run_study(tmp_path / "a.db", StudyRunConfig(*args, surgeons=SurgeonFactory(), source=FakeSource()))

    class Short(FakeSource):
        def participants(self, study_seed: int, n: int) -> list[Speed]:
            return super().participants(study_seed, n - 1)

    with pytest.raises(ConfigError, match="gave 1 participants, not 2"):
        run_study(tmp_path / "b.db", StudyRunConfig(*args, source=Short(), run_one=fake_trial))


def test_the_factorys_scales_are_applied_once() -> None:
    """A calibrated factory scales each participant's parameters; the operator of a trial gets them as stored, not
    scaled a second time (this doubled the calibrated pauses in a study once)."""
    from cosurgeon.operators.simulated import SurgeonFactory
    from cosurgeon.study.runner import SurgeonSource, simulated_participants

    src = SurgeonSource(SurgeonFactory(scales=(("planning_time", 3.0),)))
    raw = simulated_participants(0, 2)[1][1]
    stored = src.participants(0, 2)[1]
    assert stored.planning_time == raw.planning_time * 3.0
    assert src.operator(stored).params.planning_time == stored.planning_time
