"""The options behind the deployed-factor experiments (docs/learning.md, "Why the loop breaks them"): an agent held
for N ticks, the safety bound's per-component cap, the simulator's tracking bound and the loop's limits. Each does
what it says, and each left at its default changes nothing, bit for bit."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from cosurgeon.agents.registry import shared_control_agent
from cosurgeon.control.controller import SharedControlConfig
from cosurgeon.control.safety import SafetyLimits, bound_command
from cosurgeon.envs.peg_transfer import PegTransferEnv
from cosurgeon.envs.policy import HeldPolicy
from cosurgeon.errors import ConfigError
from cosurgeon.operators.base import IdleOperator
from cosurgeon.sim.peg_transfer import Workspace
from cosurgeon.task import TipPose
from cosurgeon.trial.deployed import agent_alone_trial
from cosurgeon.trial.loop import run_trial

CFG = SharedControlConfig(time_limit=3.0)
ROOT = Path(__file__).resolve().parents[2]


class Counting:
    """A stateless agent whose action changes on every call (it counts its own calls)."""

    stateless = True

    def __init__(self) -> None:
        self.calls = 0

    def reset(self) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        self.calls += 1
        return np.array([math.sin(self.calls), math.cos(self.calls), 0.3, 0.0, 1.0], dtype=np.float32)


def test_a_held_action_repeats_for_n_calls_and_reset_starts_a_new_cycle() -> None:
    inner = Counting()
    held = HeldPolicy(inner, 5)
    held.reset()
    acts = [held.act(np.zeros(19)) for _ in range(12)]
    assert inner.calls == 3  # calls 1, 6 and 11 ask the agent
    for block in (acts[0:5], acts[5:10]):
        assert all(np.array_equal(a, block[0]) for a in block)
    assert not np.array_equal(acts[4], acts[5]) and not np.array_equal(acts[9], acts[10])
    held.reset()
    held.act(np.zeros(19))
    assert inner.calls == 4  # the first call after a reset asks again
    assert held.stateless is False


def test_one_tick_is_the_agent_itself() -> None:
    a, b = Counting(), Counting()
    held = HeldPolicy(b, 1)
    assert all(np.array_equal(a.act(np.zeros(19)), held.act(np.zeros(19))) for _ in range(7))


@pytest.mark.parametrize("ticks", [0, -1, 2.5, True])
def test_a_hold_must_be_a_whole_number_of_ticks(ticks: object) -> None:
    with pytest.raises(ConfigError, match="ticks"):
        HeldPolicy(Counting(), ticks)  # type: ignore[arg-type]


def test_in_the_loop_the_agents_command_is_held_for_five_ticks() -> None:
    inner = Counting()
    r = agent_alone_trial(HeldPolicy(inner, 5), "far", "none", 0, CFG)
    dx_a = np.asarray(r.log.dx_a)
    n = len(dx_a)
    assert n == round(CFG.time_limit / CFG.control_dt)
    assert inner.calls == math.ceil(n / 5)  # the live agent; the planner rolls out copies
    blocks = dx_a[: n - n % 5].reshape(-1, 5, 3)
    assert np.array_equal(blocks, np.repeat(blocks[:, :1], 5, axis=1))
    assert not np.array_equal(blocks[0, 0], blocks[1, 0])


def _fingerprint(r) -> tuple:  # type: ignore[no-untyped-def]
    log = r.log.arrays()
    return (r.status, r.events, np.asarray(r.log.obs).tobytes(), np.asarray(r.log.action).tobytes(),
            *(np.asarray(v).tobytes() for v in log.values()))  # fmt: skip


def test_the_defaults_of_every_option_are_bit_identical_to_none() -> None:
    agent = shared_control_agent("expert", CFG)
    base = _fingerprint(agent_alone_trial(agent, "far", "none", 3, CFG))
    ws = Workspace()
    explicit = [
        {"limits": SafetyLimits(CFG.step_len, CFG.yaw_step, (ws.low, ws.high))},
        {"sim_kwargs": {"max_tracking_error": 2.0 * CFG.max_speed * CFG.control_dt}},
    ]
    for kw in explicit:
        assert _fingerprint(agent_alone_trial(shared_control_agent("expert", CFG), "far", "none", 3, CFG, **kw)) == base
    held = HeldPolicy(shared_control_agent("expert", CFG), 1)
    assert _fingerprint(agent_alone_trial(held, "far", "none", 3, CFG)) == base


def test_a_hold_changes_the_trial() -> None:
    one = agent_alone_trial(shared_control_agent("expert", CFG), "far", "none", 3, CFG)
    five = agent_alone_trial(HeldPolicy(shared_control_agent("expert", CFG), 5), "far", "none", 3, CFG)
    assert not np.array_equal(np.asarray(one.log.dx_a), np.asarray(five.log.dx_a))


def test_the_per_axis_cap_clips_components_and_the_default_caps_the_length() -> None:
    box = ((-0.1, -0.1, 0.0), (0.1, 0.1, 0.1))
    sp = TipPose(np.array([0.0, 0.0, 0.05]), 0.0)
    diagonal = np.array([0.001, 0.001, -0.003])
    norm = bound_command(sp, diagonal, 0.0, SafetyLimits(0.001, 0.03, box))
    axis = bound_command(sp, diagonal, 0.0, SafetyLimits(0.001, 0.03, box, per_axis=True))
    assert math.isclose(float(np.linalg.norm(norm.dx)), 0.001) and norm.limited == ("speed",)
    assert np.allclose(axis.dx, [0.001, 0.001, -0.001]) and axis.limited == ("speed",)
    inside = np.array([0.001, -0.001, 0.0005])  # every component within the cap, the length over it
    kept = bound_command(sp, inside, 0.0, SafetyLimits(0.001, 0.03, box, per_axis=True))
    assert kept.limited == () and np.allclose(kept.dx, inside, rtol=0, atol=1e-15)
    assert bound_command(sp, inside, 0.0, SafetyLimits(0.001, 0.03, box)).limited == ("speed",)


def test_the_tracking_bound_follows_the_rate_unless_given() -> None:
    assert math.isclose(PegTransferEnv(control_dt=0.02).sim.max_tracking_error, 0.002)
    assert math.isclose(PegTransferEnv(control_dt=0.1).sim.max_tracking_error, 0.01)
    assert PegTransferEnv(control_dt=0.02, max_tracking_error=0.01).sim.max_tracking_error == 0.01


def test_sim_kwargs_reach_the_robot_and_are_refused_with_a_given_robot() -> None:
    from cosurgeon.robots.sim import SimRobot

    seen: list[float] = []

    def look(robot, info):  # type: ignore[no-untyped-def]
        seen.append(robot.env.sim.max_tracking_error)

    cfg = SharedControlConfig(time_limit=0.1)
    run_trial(IdleOperator(), Counting(), "sup", seed=0, config=cfg, sim_kwargs={"max_tracking_error": 0.01},
              on_tick=look)  # fmt: skip
    assert seen and set(seen) == {0.01}
    robot = SimRobot()
    with pytest.raises(ConfigError, match="sim_kwargs"):
        run_trial(IdleOperator(), Counting(), "sup", config=cfg, robot=robot, sim_kwargs={"max_tracking_error": 0.01})
    robot.close()


def _script(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, str(ROOT / "scripts" / "deployed-factors.py"), *args],
                          capture_output=True, text=True, timeout=300)  # fmt: skip


@pytest.mark.parametrize(
    ("args", "says"),
    [
        (["--factors", "loop-51Hz"], "unknown factors loop-51Hz"),
        (["--conditions", "far-visual"], "unknown conditions far-visual"),
        (["--n-starts", "0"], "--n-starts must be >= 1"),
        (["--agents", "no-such-agent"], "no checkpoint"),
    ],
)
def test_the_factor_script_refuses_bad_input_in_one_line(args: list[str], says: str) -> None:
    res = _script(*args)
    assert res.returncode == 2
    assert says in res.stderr and len(res.stderr.strip().splitlines()) == 1


def test_the_factor_script_runs_one_start(tmp_path: Path) -> None:
    import json

    out = tmp_path / "f.json"
    res = _script("--agents", "expert", "--n-starts", "1", "--factors", "env-10Hz,loop-hold5", "--conditions",
                  "far-none", "--time-limit", "20", "--json", "--out", str(out))  # fmt: skip
    assert res.returncode == 0, res.stderr
    rec = json.loads(res.stdout)
    cell = rec["table"]["expert"]["loop-hold5"]["far-none"]
    assert cell["n"] == 1 and cell["success"] == 1 and len(cell["success_ci95"]) == 2
    assert json.loads(out.read_text())["starts"]["expert"]["env-10Hz"]["far-none"][0]["seed"] == 0
