"""Device adapters with injected fake backends.

These test the mapping from raw readings to commands, the dropout guard (non-finite readings and exceptions give
``valid=False``, never NaN and never an exception) and the optional-import errors. They do not test any hardware.
"""

from __future__ import annotations

import math
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pytest

from cosurgeon.errors import MissingExtraError
from cosurgeon.operators.base import HumanCommand, OperatorContext
from cosurgeon.operators.gamepad import GamepadMap, GamepadOperator, gamepad_command
from cosurgeon.operators.haptic import DEFAULT_FRAME, HapticOperator
from cosurgeon.operators.spacemouse import SpaceMouseOperator

OBS = np.zeros(19, dtype=np.float32)
DT = 0.02


def ctx(t: float = 0.0) -> OperatorContext:
    return OperatorContext(time=t, dt=DT, obs=OBS)


def assert_invalid(cmd: HumanCommand) -> None:
    assert cmd.valid is False
    assert np.all(np.isfinite(cmd.dpos)) and not np.any(cmd.dpos) and math.isfinite(cmd.dyaw)


# ------------------------------------------------------------------ gamepad


class FakePad:
    def __init__(self, axes: dict[int, float] | None = None, buttons: dict[int, bool] | None = None) -> None:
        self.axes = axes or {}
        self.buttons = buttons or {}
        self.pumps = 0
        self.fail = False

    def pump(self) -> None:
        self.pumps += 1

    def get_axis(self, i: int) -> float:
        if self.fail:
            raise OSError("unplugged")
        return self.axes.get(i, -1.0 if i == 5 else 0.0)

    def get_button(self, i: int) -> bool:
        return self.buttons.get(i, False)


def test_gamepad_mapping() -> None:
    m = GamepadMap(max_hand_speed=0.1, max_yaw_rate=1.0, dead_zone=0.1)
    pad = FakePad(axes={0: 1.0, 1: -1.0, 3: 0.55, 2: 0.05, 5: 0.8}, buttons={4: True})
    op = GamepadOperator(m, backend=pad)
    op.connect()
    cmd = op.read(ctx())
    # full right, full up (= away), right stick half down (= -z after the dead zone), yaw inside the dead zone
    np.testing.assert_allclose(cmd.dpos, [0.1 * DT, 0.1 * DT, -0.5 * 0.1 * DT], atol=1e-15)
    assert cmd.dyaw == 0.0
    assert cmd.jaw_closed and cmd.clutch and not cmd.pedal and cmd.valid
    assert pad.pumps == 1  # the event pump refreshes the joystick state each read
    pad.axes = {}
    pad.buttons = {0: True}
    cmd = op.read(ctx())
    assert not np.any(cmd.dpos) and not cmd.jaw_closed and cmd.pedal and not cmd.clutch


def test_gamepad_pure_mapping_is_continuous_at_the_dead_zone() -> None:
    m = GamepadMap(dead_zone=0.2)
    just_in = gamepad_command({0: 0.2}, {}, DT, m).dpos[0]
    just_out = gamepad_command({0: 0.2001}, {}, DT, m).dpos[0]
    assert just_in == 0.0 and 0.0 < just_out < 1e-6
    assert gamepad_command({0: 5.0}, {}, DT, m).dpos[0] == pytest.approx(m.max_hand_speed * DT)  # clipped to 1


@pytest.mark.parametrize("bad", [{0: float("nan")}, {5: float("inf")}, {2: float("-inf")}])
def test_gamepad_non_finite_reading_is_invalid(bad: dict[int, float]) -> None:
    op = GamepadOperator(backend=FakePad(axes=bad))
    assert_invalid(op.read(ctx()))


def test_gamepad_exception_is_invalid_and_not_connected_is_invalid() -> None:
    pad = FakePad()
    pad.fail = True
    assert_invalid(GamepadOperator(backend=pad).read(ctx()))
    assert_invalid(GamepadOperator().read(ctx()))  # never connected


def _block(monkeypatch: pytest.MonkeyPatch, *missing: str) -> None:
    for name in missing:
        monkeypatch.setitem(sys.modules, name, None)  # makes `import name` raise ImportError


def test_adapters_import_without_their_packages() -> None:
    # A fresh interpreter in which the vendor packages cannot be imported: importing and constructing works, and
    # connect() raises MissingExtraError naming the extra.
    code = (
        "import sys\n"
        "for m in ('pygame', 'pyspacemouse', 'forcedimension_core', 'forcedimension'):\n"
        "    sys.modules[m] = None\n"
        "import cosurgeon.operators as ops\n"
        "from cosurgeon.errors import MissingExtraError\n"
        "for cls, extra in ((ops.GamepadOperator, 'gamepad'), (ops.SpaceMouseOperator, 'spacemouse'),\n"
        "                   (ops.HapticOperator, 'haptic')):\n"
        "    op = cls()\n"
        "    try:\n"
        "        op.connect()\n"
        "    except MissingExtraError as e:\n"
        "        assert f'cosurgeon[{extra}]' in str(e), e\n"
        "    else:\n"
        "        raise SystemExit(f'{cls.__name__}.connect() did not raise')\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "ok"


def test_gamepad_missing_pygame_raises_at_connect(monkeypatch: pytest.MonkeyPatch) -> None:
    _block(monkeypatch, "pygame")
    op = GamepadOperator()
    with pytest.raises(MissingExtraError, match=r"cosurgeon\[gamepad\]"):
        op.connect()


# ------------------------------------------------------------------ SpaceMouse


class FakePuck:
    def __init__(self) -> None:
        self.state = SimpleNamespace(t=0.0, x=0.0, y=0.0, z=0.0, roll=0.0, pitch=0.0, yaw=0.0, buttons=[0, 0])
        self.fail = False

    def read(self) -> SimpleNamespace:
        if self.fail:
            raise OSError("hid read failed")
        return self.state


def test_spacemouse_mapping_and_jaw_toggle() -> None:
    puck = FakePuck()
    op = SpaceMouseOperator(backend=puck)
    puck.state.x, puck.state.z, puck.state.yaw = 1.0, -1.0, 1.0
    cmd = op.read(ctx())
    np.testing.assert_allclose(cmd.dpos, [0.1 * DT, 0.0, -0.1 * DT], atol=1e-15)
    assert cmd.dyaw == pytest.approx(-1.0 * DT)  # twist clockwise = negative yaw
    assert not cmd.jaw_closed and not cmd.clutch and not cmd.pedal  # two buttons: no pedal
    puck.state.buttons = [1, 1]
    cmd = op.read(ctx())
    assert cmd.clutch and cmd.jaw_closed  # right button pressed: jaws toggle closed
    assert op.read(ctx()).jaw_closed  # still held: no second toggle
    puck.state.buttons = [0, 0]
    assert op.read(ctx()).jaw_closed
    puck.state.buttons = [0, 1]
    assert not op.read(ctx()).jaw_closed  # pressed again: open


def test_spacemouse_bad_readings_are_invalid() -> None:
    puck = FakePuck()
    op = SpaceMouseOperator(backend=puck)
    puck.state.y = float("nan")
    assert_invalid(op.read(ctx()))
    puck.state.y = 0.0
    puck.fail = True
    assert_invalid(op.read(ctx()))
    puck.fail = False
    puck.state = None  # type: ignore[assignment]  # a driver returning garbage
    assert_invalid(op.read(ctx()))


def test_spacemouse_missing_package_raises_at_connect(monkeypatch: pytest.MonkeyPatch) -> None:
    _block(monkeypatch, "pyspacemouse")
    with pytest.raises(MissingExtraError, match=r"cosurgeon\[spacemouse\]"):
        SpaceMouseOperator().connect()


# ------------------------------------------------------------------ haptic


class FakeOmega:
    def __init__(self) -> None:
        self.pos = (0.0, 0.0, 0.0)
        self.angle = 0.5
        self.buttons = {0: False, 1: False}
        self.fail = False

    def position(self) -> tuple[float, float, float]:
        if self.fail:
            raise RuntimeError("dhdGetPosition failed")
        return self.pos

    def gripper_angle(self) -> float:
        return self.angle

    def button(self, index: int) -> bool:
        return self.buttons[index]


def test_haptic_position_differences_in_the_task_frame() -> None:
    dev = FakeOmega()
    op = HapticOperator(backend=dev)
    op.connect()
    dev.pos = (0.01, 0.02, 0.03)
    first = op.read(ctx())
    assert first.valid and not np.any(first.dpos)  # the first reading gives no jump
    dev.pos = (0.005, 0.025, 0.04)  # device: -5 mm x (away from the operator), +5 mm y (right), +10 mm z
    cmd = op.read(ctx())
    np.testing.assert_allclose(cmd.dpos, [0.005, 0.005, 0.01], atol=1e-12)  # task: right, away, up
    np.testing.assert_allclose(DEFAULT_FRAME @ DEFAULT_FRAME.T, np.eye(3))
    assert not cmd.jaw_closed
    dev.angle = 0.1
    dev.buttons = {0: True, 1: True}
    cmd = op.read(ctx())
    assert cmd.jaw_closed and cmd.clutch and cmd.pedal


def test_haptic_dropout_is_invalid_and_never_jumps() -> None:
    dev = FakeOmega()
    op = HapticOperator(backend=dev)
    op.read(ctx())
    dev.pos = (float("nan"), 0.0, 0.0)
    assert_invalid(op.read(ctx()))
    dev.pos = (0.05, 0.0, 0.0)  # the hand moved during the dropout
    assert op.read(ctx()).valid and not np.any(op.read(ctx()).dpos)
    dev.fail = True
    assert_invalid(op.read(ctx()))
    dev.fail = False
    dev.angle = float("inf")
    assert_invalid(op.read(ctx()))


def test_haptic_missing_bindings_raise_at_connect(monkeypatch: pytest.MonkeyPatch) -> None:
    _block(monkeypatch, "forcedimension_core", "forcedimension_core.dhd", "forcedimension", "forcedimension.dhd")
    with pytest.raises(MissingExtraError, match=r"cosurgeon\[haptic\]"):
        HapticOperator().connect()


# ------------------------------------------------------------------ lifecycle (shared by the adapters)


class ClosablePad(FakePad):
    def __init__(self) -> None:
        super().__init__()
        self.closed = 0

    def close(self) -> None:
        self.closed += 1


def test_injected_backend_is_never_closed() -> None:
    pad = ClosablePad()
    with GamepadOperator(backend=pad) as op:
        assert op.read(ctx()).valid
    assert pad.closed == 0
    assert op.read(ctx()).valid  # still the injected backend


def test_opened_backend_is_closed_once_by_the_context_manager(monkeypatch: pytest.MonkeyPatch) -> None:
    pad = ClosablePad()
    monkeypatch.setattr(GamepadOperator, "_open", lambda self: pad)
    op = GamepadOperator()
    assert_invalid(op.read(ctx()))  # not connected yet
    with op:
        assert op.read(ctx()).valid
        op.connect()  # already open: opens nothing more
    assert pad.closed == 1
    assert_invalid(op.read(ctx()))  # disconnected
    op.disconnect()  # idempotent
    assert pad.closed == 1


def test_haptic_connect_forgets_the_last_position() -> None:
    dev = SimpleNamespace(position=lambda: (0.0, 0.0, 0.0), gripper_angle=lambda: 1.0, button=lambda i: False)
    op = HapticOperator(backend=dev)
    op.read(ctx())
    dev.position = lambda: (0.01, 0.0, 0.0)
    op.connect()  # an injected backend: nothing opened, but the next reading gives no motion
    assert not np.any(op.read(ctx()).dpos)
