"""The simulated surgeon in closed loop with the real environment.

The loops here are small stand-ins for the control layer: each tick the command is read, the hand displacement is
scaled by the motion scale unless the clutch is pressed, and turned into the env's velocity action. They test the
operator, not the runner (one test at the end runs it through ``cosurgeon.trial.loop.run_trial`` as well).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy import signal

from cosurgeon.envs.peg_transfer import PegTransferEnv
from cosurgeon.errors import ConfigError
from cosurgeon.experts.scripted import ScriptedExpert
from cosurgeon.operators.base import HumanCommand, OperatorContext
from cosurgeon.operators.population import SurgeonPopulation
from cosurgeon.operators.simulated import SimulatedSurgeon, SurgeonParams, SurgeonStats
from cosurgeon.study import metrics

SCALE = 0.2  # dVRK default motion scale
DT = 0.04  # [s] control period of the closed-loop tests (25 Hz)
TYPICAL = SurgeonParams()


@dataclass
class Trial:
    success: bool
    time: float  # [s]
    cmds: list[HumanCommand]
    hands: NDArray[np.float64]  # (T, 3) hand position relative to home [m]
    stats: SurgeonStats
    failures: list[str]


def to_action(cmd: HumanCommand, env: PegTransferEnv, scale: float = SCALE) -> NDArray[np.float32]:
    """The tiny runner: tool displacement = scaled hand displacement unless clutched; jaw from jaw_closed."""
    a = np.zeros(5, dtype=np.float32)
    if cmd.valid and not cmd.clutch:
        a[:3] = np.clip(cmd.dpos * scale / (env.max_speed * env.control_dt), -1.0, 1.0)
        a[3] = np.clip(cmd.dyaw / (env.max_yaw_rate * env.control_dt), -1.0, 1.0)
    a[4] = -1.0 if cmd.jaw_closed else 1.0
    return a


def run_fc(
    params: SurgeonParams,
    target: str,
    obstacle: str = "none",
    seed: int = 0,
    control_dt: float = DT,
    time_limit: float = 90.0,
) -> Trial:
    env = PegTransferEnv(target=target, obstacle=obstacle, control_dt=control_dt, time_limit=time_limit)
    surgeon = SimulatedSurgeon(params)
    obs, info = env.reset(seed=seed)
    surgeon.reset(seed=seed)
    t, cmds, hands, failures = 0.0, [], [], []
    while True:
        ctx = OperatorContext(
            time=t, dt=control_dt, obs=obs, mode="fc", motion_scale=SCALE, target=target, obstacle=obstacle
        )
        cmd = surgeon.read(ctx)
        obs, _, terminated, truncated, info = env.step(to_action(cmd, env))
        cmds.append(cmd)
        hands.append(surgeon.hand_position)
        failures.extend(info["failure"])
        t = float(info["time"])
        if terminated or truncated:
            break
    env.close()
    return Trial(bool(info["is_success"]), t, cmds, np.array(hands), surgeon.stats, failures)


@functools.cache
def fc_trial(target: str, seed: int, obstacle: str = "none") -> Trial:
    return run_fc(TYPICAL, target, obstacle, seed)


@functools.cache
def expert_time(target: str, seed: int, obstacle: str = "none") -> float:
    env = PegTransferEnv(target=target, obstacle=obstacle, control_dt=DT, time_limit=90.0)
    expert = ScriptedExpert.for_env(env)
    obs, info = env.reset(seed=seed)
    expert.reset()
    while True:
        obs, _, terminated, truncated, info = env.step(expert.act(obs))
        if terminated or truncated:
            break
    assert info["is_success"]
    return float(info["time"])


def clutch_presses(cmds: list[HumanCommand]) -> int:
    c = np.array([cmd.clutch for cmd in cmds])
    return int(np.sum(c[1:] & ~c[:-1]) + int(c[0]))


# ------------------------------------------------------------------ fully manual control


@pytest.mark.parametrize("target", ["far", "close"])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_fc_completes_the_transfer_and_is_slower_than_the_expert(target: str, seed: int) -> None:
    trial = fc_trial(target, seed)
    assert trial.success, f"{target} seed {seed}: not done in 90 s ({trial.stats})"
    assert trial.time > 2.0 * expert_time(target, seed)
    assert all(c.valid and np.all(np.isfinite(c.dpos)) for c in trial.cmds)


def test_fc_completes_around_the_physical_obstacle() -> None:
    trial = run_fc(TYPICAL, "far", "physical", seed=1)
    assert trial.success
    assert "collision" not in trial.failures


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_far_transfer_needs_the_clutch_and_the_hand_stays_in_its_workspace(seed: int) -> None:
    trial = fc_trial("far", seed)
    presses = clutch_presses(trial.cmds)
    assert presses >= 1
    assert presses == trial.stats.clutch_presses
    radius = np.linalg.norm(trial.hands, axis=1)
    # Strokes are planned to end inside; motor noise (SD ~ noise_cv x stroke length) may carry the hand a little out.
    assert radius.max() <= TYPICAL.workspace_radius + 0.015
    assert np.mean(radius > TYPICAL.workspace_radius) < 0.05
    # while the clutch is held the hand moves back towards home
    c = np.array([cmd.clutch for cmd in trial.cmds])
    start = np.flatnonzero(c[1:] & ~c[:-1]) + 1
    end = np.flatnonzero(c[:-1] & ~c[1:]) + 1
    for s, e in zip(start, end, strict=False):
        assert radius[e] < radius[s]


def test_without_a_workspace_limit_there_is_no_clutching() -> None:
    trial = run_fc(replace(TYPICAL, workspace_radius=5.0), "far", seed=0)
    assert trial.success
    assert clutch_presses(trial.cmds) == 0


def test_a_sample_of_participants_completes_the_close_transfer() -> None:
    for i, params in enumerate(SurgeonPopulation(seed=11).sample(3)):
        trial = run_fc(params, "close", seed=100 + i)
        assert trial.success, (i, params)


def test_tremor_puts_energy_in_the_8_12_hz_band() -> None:
    dt = 0.02  # 50 Hz: Nyquist 25 Hz, above the tremor band (control_dt must be a multiple of the 4 ms step)
    with_tremor = run_fc(TYPICAL, "close", seed=3, control_dt=dt)
    without = run_fc(replace(TYPICAL, tremor_rms=0.0), "close", seed=3, control_dt=dt)

    def band_power(trial: Trial) -> tuple[float, float]:
        d = np.array([c.dpos for c in trial.cmds])
        f, pxx = signal.welch(d, fs=1.0 / dt, nperseg=256, axis=0)
        p = pxx.sum(axis=1)
        band = (f >= 8.0) & (f <= 12.0)
        high = f > 5.0
        return float(p[band].mean()), float(f[high][np.argmax(p[high])])

    p_with, peak_with = band_power(with_tremor)
    p_without, _ = band_power(without)
    assert p_with > 4.0 * p_without  # most of the 8-12 Hz energy is the tremor (the rest: motor noise, strokes)
    assert 8.0 <= peak_with <= 12.0  # above the voluntary range the spectrum peaks in the tremor band


def test_an_idle_hand_is_tremor_only() -> None:
    dt = 0.02
    env = PegTransferEnv(target="far", control_dt=dt)
    obs, _ = env.reset(seed=0)
    surgeon = SimulatedSurgeon(replace(TYPICAL, pedal_probability=0.0))
    surgeon.reset(seed=0)
    # SEG-A away from the targets with the agent in charge (and no take-over): the surgeon keeps its hands still
    d = np.array(
        [
            surgeon.read(OperatorContext(time=k * dt, dt=dt, obs=obs, mode="seg-a", authority="agent")).dpos
            for k in range(500)
        ]
    )
    assert surgeon.stats.strokes == 0
    f, pxx = signal.welch(d, fs=1.0 / dt, nperseg=250, axis=0)
    p = pxx.sum(axis=1)
    assert 8.0 <= f[int(np.argmax(p))] <= 12.0
    assert p[(f >= 7.0) & (f <= 13.0)].sum() > 0.9 * p.sum()
    # the hand position's RMS about its mean is the tremor amplitude [m]
    h = np.cumsum(d, axis=0)
    np.testing.assert_allclose(np.std(h, axis=0), TYPICAL.tremor_rms, rtol=0.25)


def test_reaction_delay_before_the_first_movement() -> None:
    env = PegTransferEnv(target="far", control_dt=DT)
    obs, _ = env.reset(seed=0)
    quiet = replace(TYPICAL, reaction_time=0.3, tremor_rms=0.0)
    surgeon = SimulatedSurgeon(quiet)
    surgeon.reset(seed=0)
    moved_at = None
    for k in range(30):
        t = round(k * DT, 10)
        cmd = surgeon.read(OperatorContext(time=t, dt=DT, obs=obs, motion_scale=SCALE, target="far"))
        if np.linalg.norm(cmd.dpos) > 0 or cmd.clutch:
            moved_at = t
            break
    # the first sub-movement starts one reaction time in; its first tick of motion follows one tick later
    assert moved_at is not None and 0.3 <= moved_at <= 0.3 + 2 * DT


def test_same_seed_same_commands_and_other_seed_other_commands() -> None:
    a = run_fc(TYPICAL, "close", seed=5, time_limit=8.0)
    b = run_fc(TYPICAL, "close", seed=5, time_limit=8.0)
    c = run_fc(TYPICAL, "close", seed=6, time_limit=8.0)
    da, db = np.array([x.dpos for x in a.cmds]), np.array([x.dpos for x in b.cmds])
    np.testing.assert_array_equal(da, db)
    assert [x.clutch for x in a.cmds] == [x.clutch for x in b.cmds]
    n = min(len(a.cmds), len(c.cmds))
    assert not np.array_equal(da[:n], np.array([x.dpos for x in c.cmds])[:n])


def test_a_nan_observation_gives_invalid_and_leaves_the_state_alone() -> None:
    env = PegTransferEnv(target="close", control_dt=DT)
    obs, _ = env.reset(seed=0)
    bad = obs.copy()
    bad[2] = np.nan
    ticks = [round(k * DT, 10) for k in range(20)]
    one, two = SimulatedSurgeon(), SimulatedSurgeon()
    one.reset(seed=1)
    two.reset(seed=1)
    for i, t in enumerate(ticks):
        if i == 10:
            cmd = one.read(OperatorContext(time=t, dt=DT, obs=bad, target="close"))
            assert cmd.valid is False and not np.any(cmd.dpos)
            continue
        c1 = one.read(OperatorContext(time=t, dt=DT, obs=obs, target="close"))
        c2 = two.read(OperatorContext(time=t, dt=DT, obs=obs, target="close"))
        if i < 10:
            np.testing.assert_array_equal(c1.dpos, c2.dpos)
    assert one.read(OperatorContext(time=1.0, dt=DT, obs=obs, motion_scale=0.0)).valid is False


# ------------------------------------------------------------------ perception


def test_perception_error_is_larger_for_the_hidden_close_peg_and_shrinks_near_the_target() -> None:
    env = PegTransferEnv(target="close", control_dt=DT)
    obs, _ = env.reset(seed=0, options={"tip_pos": [0.05, 0.04, 0.07]})
    goal = obs[15:18].astype(np.float64)
    tab = (obs[:3] + obs[12:15]).astype(np.float64)
    surgeon = SimulatedSurgeon(TYPICAL)

    def rms_error(obstacle: str, o: NDArray[np.float32]) -> tuple[float, float]:
        eg, et = [], []
        for seed in range(300):
            surgeon.reset(seed=seed)
            seen = surgeon.perceived(OperatorContext(time=0.0, dt=DT, obs=o, target="close", obstacle=obstacle))
            assert seen is not None
            eg.append(np.linalg.norm(seen.goal - goal))
            et.append(np.linalg.norm(seen.tab - tab))
        return float(np.sqrt(np.mean(np.square(eg)))), float(np.sqrt(np.mean(np.square(et))))

    goal_plain, tab_far = rms_error("none", obs)
    goal_hidden, _ = rms_error("visual", obs)
    assert goal_hidden / goal_plain == pytest.approx(TYPICAL.occlusion_factor, rel=1e-6)  # same draws, scaled
    assert 0.001 < goal_plain < 0.02  # a few millimetres
    near, _ = env.reset(seed=0, options={"tip_pos": (tab + np.array([0.0, 0.0, 0.004])).tolist()})
    _, tab_near = rms_error("none", near)
    assert tab_near < 0.5 * tab_far  # next to the tab it is seen much better


# ------------------------------------------------------------------ shared modes


def _static_context(mode: str, agent_velocity: NDArray[np.float64], authority: str = "agent", **kw: object):
    env = PegTransferEnv(target="far", control_dt=DT)
    obs, _ = env.reset(seed=4)

    def ctx(t: float) -> OperatorContext:
        return OperatorContext(
            time=t,
            dt=DT,
            obs=obs,
            mode=mode,
            authority=authority,
            agent_velocity=agent_velocity,
            motion_scale=SCALE,
            target="far",
            **kw,  # type: ignore[arg-type]
        )

    return obs, ctx


def _intended_direction(mode: str) -> NDArray[np.float64]:
    obs, ctx = _static_context(mode, np.zeros(3))
    s = SimulatedSurgeon(TYPICAL)
    s.reset(seed=0)
    wp = s.intended_waypoint(ctx(0.0))
    assert wp is not None
    d = wp - obs[:3]
    return d / np.linalg.norm(d)


def _hand_motion(mode: str, agent_velocity: NDArray[np.float64], seconds: float, authority: str = "agent"):
    _, ctx = _static_context(mode, agent_velocity, authority)
    s = SimulatedSurgeon(TYPICAL)
    s.reset(seed=0)
    cmds = [s.read(ctx(round(k * DT, 10))) for k in range(round(seconds / DT))]
    net = np.sum([c.dpos for c in cmds if not c.clutch], axis=0)
    return net, s.stats


def test_sup_stays_passive_when_the_agent_goes_its_way_and_intervenes_when_it_does_not() -> None:
    u = _intended_direction("sup")
    # 1.5 s: shorter than the no-progress patience (2 s), so only the direction rule can fire in this frozen scene
    along, st_along = _hand_motion("sup", 0.03 * u, 1.5)
    away, st_away = _hand_motion("sup", -0.03 * u, 1.5)
    assert st_along.interventions == 0 and st_along.strokes == 0
    assert np.linalg.norm(along) < 0.001  # tremor only [m]
    assert st_away.interventions == 1
    assert np.linalg.norm(away) > 0.02  # a real hand movement [m] ...
    assert float(away @ u) > 0.9 * np.linalg.norm(away)  # ... towards its own path


def test_sup_intervenes_when_the_agent_stalls() -> None:
    net, stats = _hand_motion("sup", np.zeros(3), 4.0)  # nothing moves for longer than the patience
    assert stats.interventions == 1 and np.linalg.norm(net) > 0.02


def test_seg_lets_the_agent_approach_and_acts_when_given_authority() -> None:
    u = _intended_direction("seg-a")
    off, st_off = _hand_motion("seg-a", 0.03 * u, 2.0, authority="agent")
    on, st_on = _hand_motion("seg-a", 0.03 * u, 2.0, authority="human")
    assert st_off.strokes == 0 and np.linalg.norm(off) < 0.001
    assert st_on.strokes >= 1 and float(on @ u) > 0.02


def _shared_trial(
    mode: str, agent_kind: str, seed: int, params: SurgeonParams = TYPICAL, time_limit: float = 30.0
) -> tuple[bool, float, SurgeonStats, list[HumanCommand]]:
    """A small shared-control loop: the agent is the scripted expert (or a spoiled version of it); in SUP the tool
    moves by agent + scaled human displacement (eq. 1 at k = 0); in SEG-A the agent drives alone until the tool is
    within 15 mm of its target or the pedal was pressed, then the human alone."""
    env = PegTransferEnv(target="far", obstacle="physical", control_dt=DT, time_limit=time_limit)
    expert = ScriptedExpert.for_env(env)
    surgeon = SimulatedSurgeon(params)
    obs, info = env.reset(seed=seed)
    surgeon.reset(seed=seed)
    expert.reset()
    t, v_agent, pedal, authority, cmds = 0.0, np.zeros(3), False, "agent", []
    step = env.max_speed * DT
    while True:
        ctx = OperatorContext(
            time=t,
            dt=DT,
            obs=obs,
            mode=mode,
            authority=authority,
            agent_velocity=v_agent,
            motion_scale=SCALE,
            target="far",
            obstacle="physical",
        )
        cmd = surgeon.read(ctx)
        cmds.append(cmd)
        pedal = pedal or cmd.pedal
        act = expert.act(obs).astype(np.float64)
        if agent_kind == "away":
            act[:3] = -act[:3]
        elif agent_kind == "straight" and obs[18] > 0.5:  # carries the block straight at the goal, low: into the pillar
            aim = obs[15:18] + np.array([0.0, 0.0, 0.012]) + (obs[:3] - obs[5:8])
            d = (aim - obs[:3]) / step
            act[:3] = d / max(1.0, float(np.linalg.norm(d)))
        dx_a = act[:3] * step
        human = cmd.dpos * SCALE if (cmd.valid and not cmd.clutch) else np.zeros(3)
        a = np.zeros(5, dtype=np.float32)
        if authority == "human":
            a = to_action(cmd, env)
        else:
            dx = dx_a + human if mode == "sup" else dx_a
            a[:3] = np.clip(dx / step, -1, 1)
            a[3:] = act[3:]
        v_agent = dx_a / DT
        obs, _, terminated, truncated, info = env.step(a)
        t = float(info["time"])
        if mode == "seg-a":
            grasped = obs[18] > 0.5
            near = np.hypot(*(obs[5:7] - obs[15:17])) < 0.015 if grasped else np.linalg.norm(obs[12:15]) < 0.015
            authority = "human" if (near or pedal) else "agent"
        if terminated or truncated:
            break
    env.close()
    return bool(info["is_success"]), t, surgeon.stats, cmds


def test_sup_with_a_good_agent_needs_little_human_input() -> None:
    for seed in (0, 1, 2):
        ok, t_sup, stats, _ = _shared_trial("sup", "expert", seed)
        assert ok and stats.interventions <= 1
        fc = fc_trial("far", seed, "physical")
        assert stats.voluntary_path < 0.1 * fc.stats.voluntary_path
        assert t_sup < fc.time


def test_sup_intervenes_against_an_agent_going_the_wrong_way() -> None:
    _, _, stats, _ = _shared_trial("sup", "away", 0, time_limit=6.0)
    assert stats.interventions >= 1
    assert stats.voluntary_path > 0.1  # [m] of hand motion in 6 s


def test_seg_a_pedal_when_the_agent_heads_into_the_obstacle() -> None:
    willing = replace(TYPICAL, pedal_probability=1.0)
    ok, _, stats, cmds = _shared_trial("seg-a", "straight", 0, params=willing, time_limit=60.0)
    assert stats.pedal_presses == 1 and any(c.pedal for c in cmds)
    assert ok  # having taken over, it finishes the transfer itself
    never = replace(TYPICAL, pedal_probability=0.0)
    _, _, stats, cmds = _shared_trial("seg-a", "straight", 0, params=never, time_limit=10.0)
    assert stats.pedal_presses == 0 and not any(c.pedal for c in cmds)


def test_params_are_validated() -> None:
    with pytest.raises(ConfigError):
        SurgeonParams(reaction_time=-0.1)
    with pytest.raises(ConfigError):
        SurgeonParams(tremor_hz=20.0)
    with pytest.raises(ConfigError):
        SurgeonParams(pedal_probability=1.5)
    with pytest.raises(ConfigError):
        SurgeonParams(perception_sd=float("nan"))


# ------------------------------------------------------------------ through the real runner


def test_runs_through_the_shared_control_runner() -> None:
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.trial.loop import run_trial

    cfg = SharedControlConfig(time_limit=90.0)
    env = PegTransferEnv(target="far", obstacle="physical", control_dt=cfg.control_dt)
    fc = run_trial(SimulatedSurgeon(), None, "fc", "far", "physical", seed=1, config=cfg)
    sup = run_trial(SimulatedSurgeon(), ScriptedExpert.for_env(env), "sup", "far", "physical", seed=1, config=cfg)
    assert fc.placed and sup.placed
    assert metrics.clutch_count(fc) >= 1
    assert sup.completion_time < fc.completion_time and metrics.human_input(sup) < 0.2 * metrics.human_input(fc)


#: The agents of the traced trials below: the per-peg pair the dVRK study used until 2026-12-20 (the 2026-12-13
#: checkpoints, since retrained; kept as test fixtures so that these traces stay what they were).
_FIXTURES = Path(__file__).resolve().parents[1] / "fixtures" / "agents"
_TRACED_PAIR = f"{_FIXTURES / 'tgail-20261213'}+{_FIXTURES / 'tgail-close-20261213'}"
#: The dVRK calibration the traced trials were read with (r1's, shipped until model r3; registered/REVISIONS.md).
_TRACED_CALIBRATION = _FIXTURES.parent / "calibrations" / "dvrk-r1.json"


def test_seg_a_surgeon_plans_from_where_the_agent_left_the_tool() -> None:
    """Given the tool on the hand-over circle, the surgeon moves it on to the tab. The route it planned at the start
    (from where the tool was then) led it back out of the circle: the authority went back and forth every few
    seconds until it pressed the pedal at 33 s. This is the traced trial (docs/study.md): calibrated participant 1,
    trial 6 of the dVRK predictions (SEG-A, close peg, shipped tGAIL agents)."""
    from cosurgeon.agents.registry import shared_control_agent
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.study.calibration import load_calibration
    from cosurgeon.study.runner import SurgeonSource, trial_seed
    from cosurgeon.trial.loop import run_trial

    source = SurgeonSource(load_calibration(_TRACED_CALIBRATION).factory())
    person = source.participants(0, 4)[1]
    cfg = SharedControlConfig(time_limit=300.0)  # the dVRK protocol's
    agent = shared_control_agent(_TRACED_PAIR, cfg)
    r = run_trial(source.operator(person), agent, "seg-a", "close", "none", seed=trial_seed(0, 1, 6), config=cfg)
    grasp = next((e["time"] for e in r.events if e["kind"] == "grasp"), r.completion_time)
    switches = [e["to"] for e in r.events if e["kind"] == "authority" and e["time"] < grasp]
    assert switches == ["agent", "human"]
    assert not any(e["kind"] == "pedal" for e in r.events) and grasp < 20.0


def test_after_two_missed_grasps_the_surgeon_backs_off_and_grasps_again() -> None:
    """The traced trial (docs/study.md: calibrated participant 0, trial 9 of the dVRK predictions, SEG-A, close peg):
    the agent left the tool low beside the tab, and the surgeon closed the jaws on the same spot every 4 s until the
    trial timed out at 300 s. Backing off to above the tab after two misses, it places the block. The trial was traced
    under r3's jaw rule in SEG (``seg_jaw="law"``: the agent's jaw while it drives), whose releases gave the misses;
    the test keeps that rule, since under r6's ``hold`` the same trial does not miss."""
    from cosurgeon.agents.registry import shared_control_agent
    from cosurgeon.control.controller import SharedControlConfig
    from cosurgeon.study.calibration import load_calibration
    from cosurgeon.study.runner import SurgeonSource, trial_seed
    from cosurgeon.trial.loop import run_trial

    source = SurgeonSource(load_calibration(_TRACED_CALIBRATION).factory())
    person = source.participants(0, 4)[0]
    cfg = SharedControlConfig(time_limit=300.0, seg_jaw="law")
    agent = shared_control_agent(_TRACED_PAIR, cfg)
    r = run_trial(source.operator(person), agent, "seg-a", "close", "none", seed=trial_seed(0, 0, 9), config=cfg)
    assert r.status != "timeout" and r.placed
    assert sum(e["kind"] == "grasp" for e in r.events) >= 2  # it did miss (the block slipped) before it held it
