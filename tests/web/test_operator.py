"""The page's input as an Operator: the same HumanCommand as a local keyboard and gamepad, the late-input rule, and the
counts of dropped frames and round trips (a clock injected; no server)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pydantic", reason="needs the web extra: pip install 'cosurgeon[web]'")

from cosurgeon.operators.base import OperatorContext
from cosurgeon.operators.gamepad import GamepadMap, gamepad_command
from cosurgeon.operators.keyboard import KeyboardOperator
from cosurgeon.web.operator import InputMessage, PadState, RemoteOperator


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _ctx(t: float = 0.0) -> OperatorContext:
    return OperatorContext(time=t, dt=0.02, obs=np.zeros(19, dtype=np.float32))


def _msg(seq: int, keys: str = "", jaw: int = 0, **kw: object) -> InputMessage:
    return InputMessage.model_validate({"type": "input", "seq": seq, "keys": keys, "jaw": jaw, **kw})


def test_keys_give_the_local_keyboards_command() -> None:
    op, local = RemoteOperator(clock=Clock()), KeyboardOperator()
    op.receive(_msg(0, "WDC", jaw=4))
    op.receive(_msg(1, "WDC", jaw=5))  # one space press since the first message: the jaws toggle closed
    for k in "WDC":
        local.press(k)
    local.press(" ")
    got, want = op.read(_ctx()), local.read(_ctx())
    assert np.allclose(got.dpos, want.dpos) and got.jaw_closed and want.jaw_closed and got.clutch == want.clutch


def test_a_pad_gives_the_local_gamepads_command() -> None:
    op = RemoteOperator(clock=Clock())
    pad = {"axes": [0.5, -1.0, 0.0, 0.3], "trigger": 0.9, "clutch": False, "pedal": True}
    op.receive(_msg(0, pad=pad))
    want = gamepad_command({0: 0.5, 1: -1.0, 2: 0.0, 3: 0.3, 5: 0.8}, {4: False, 0: True}, 0.02, GamepadMap())
    got = op.read(_ctx())
    assert np.allclose(got.dpos, want.dpos) and got.jaw_closed and got.pedal and not got.clutch
    assert PadState.model_validate(pad).trigger == 0.9


def test_late_or_missing_input_is_an_invalid_command_and_counted() -> None:
    clock = Clock()
    op = RemoteOperator(stale_after=0.1, clock=clock)
    assert not op.read(_ctx()).valid  # nothing yet
    op.receive(_msg(0, "W"))
    clock.t += 0.099
    assert op.read(_ctx()).valid
    clock.t += 0.002  # 101 ms old
    cmd = op.read(_ctx())
    assert not cmd.valid and not cmd.clutch and not np.any(cmd.dpos)
    assert op.stats()["late_ticks"] == 2


def test_sequence_gaps_are_dropped_frames_and_old_messages_are_ignored() -> None:
    op = RemoteOperator(clock=Clock())
    for seq in (0, 1, 4, 3, 5, 9):
        op.receive(_msg(seq))
    s = op.stats()
    assert s["input_frames"] == 5 and s["dropped_frames"] == 2 + 3  # 0, 1, 4, 5, 9 taken; 3 late


def test_an_echoed_ping_is_a_round_trip_and_an_unknown_echo_is_not() -> None:
    clock = Clock()
    op = RemoteOperator(clock=clock)
    ping = op.ping()
    clock.t += 0.012
    op.receive(_msg(0, echo=ping))
    op.receive(_msg(1, echo=ping))  # echoed twice: counted once
    op.receive(_msg(2, echo=12345.0))  # never sent
    s = op.stats()
    assert s["rtt_samples"] == 1 and s["rtt_p50_ms"] == pytest.approx(12.0)
