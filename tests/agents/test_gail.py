"""GAIL family mechanics: start selectors (incl. tGAIL's rule), discriminator, reward wrapper, training, resume."""

from __future__ import annotations

import json
import math
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from cosurgeon.agents.gail import (
    DemoStarts,
    Discriminator,
    GAILConfig,
    GAILPolicy,
    TransverseStarts,
    UniformStarts,
    train_gail,
    update_discriminator,
)
from cosurgeon.data.demos import load_demos, record_demos
from cosurgeon.errors import ConfigError, CosurgeonError


@pytest.fixture(scope="module")
def demos(tmp_path_factory: pytest.TempPathFactory) -> list:
    out = tmp_path_factory.mktemp("gail") / "demos"
    record_demos(out, n=2, seed=3)
    return load_demos(out)


def test_demo_starts_replay_the_demonstration_start(demos: list) -> None:
    sel = DemoStarts(demos)
    _, opts = sel.sample(np.random.default_rng(0))
    assert opts == demos[0].options
    assert UniformStarts().sample(np.random.default_rng(0)) == (-1, None)


def test_transverse_picks_the_worst_start_point(demos: list) -> None:
    sel = TransverseStarts(demos, (-0.09, -0.05, 0.03), (0.09, 0.05, 0.08), grid=(2, 2, 1), stride=10)
    n_traj = sum(len(range(0, len(t), 10)) for t in demos)
    assert len(sel.candidates) == n_traj + 4
    assert any(c.get("grasped") for c in sel.candidates)  # transfer-stage states along the trajectories
    rng = np.random.default_rng(0)
    sel.begin_iteration(rng)
    first = sel.current
    assert first == 0  # all untried at failure 1: least tried, then lowest index
    sel.record(first, success=True)
    sel.begin_iteration(rng)
    assert sel.current != first  # its failure estimate dropped below the untried ones
    for j in range(len(sel.candidates)):  # everyone succeeds except candidate 5
        sel.record(j, success=j != 5)
    sel.begin_iteration(rng)
    assert sel.current == 5
    assert sel.sample(rng) == (5, sel.candidates[5])
    state = sel.state_dict()
    other = TransverseStarts(demos, (-0.09, -0.05, 0.03), (0.09, 0.05, 0.08), grid=(2, 2, 1), stride=10)
    other.load_state_dict(state)
    np.testing.assert_array_equal(other.failure, sel.failure)


def test_prioritised_rule_samples_in_proportion(demos: list) -> None:
    sel = TransverseStarts(
        demos, (-0.09, -0.05, 0.03), (0.09, 0.05, 0.08), grid=(1, 1, 1), stride=50, rule="prioritised"
    )
    sel.failure[:] = 0.0
    sel.failure[1] = 1.0
    rng = np.random.default_rng(1)
    picks = [sel.sample(rng)[0] for _ in range(400)]
    assert np.mean(np.array(picks) == 1) > 0.6


def _tiny(variant: str, iterations: int = 2, **changes: object) -> GAILConfig:
    """A training budget of ``iterations`` rollouts of 2 environments x 150 steps, evaluated on one episode."""
    base = {"total_timesteps": iterations * 2 * 150, "n_envs": 2, "n_steps": 150, "batch_size": 150, "eval_every": 1,
            "eval_episodes": 1, "bc_epochs": 2}  # fmt: skip
    return GAILConfig(variant=variant, **{**base, **changes})


def test_discriminator_learns_to_separate() -> None:
    disc = Discriminator(19, 5, (32, 32), 1e-2, seed=0)
    rng = np.random.default_rng(0)
    expert = disc.inputs(rng.normal(0, 1, (256, 19)), np.full((256, 5), 0.5))
    gen = disc.inputs(rng.normal(0, 1, (256, 19)), np.full((256, 5), -0.5))
    before = update_discriminator(disc, expert, gen, 1, 128, rng)["disc_loss"]
    after = update_discriminator(disc, expert, gen, 200, 128, rng)
    assert after["disc_loss"] < 0.1 < before
    assert after["d_expert"] > 0.9 > 0.1 > after["d_generator"]
    r_exp, r_gen = disc.reward(expert).mean(), disc.reward(gen).mean()
    assert r_exp > r_gen > 0  # -log(1 - D) is positive and larger for expert-like pairs


def test_config_validation() -> None:
    with pytest.raises(ConfigError, match="variant"):
        GAILConfig(variant="bc")
    with pytest.raises(ConfigError, match="whole training episode"):
        GAILConfig(n_steps=20)


@pytest.mark.parametrize("variant", ["gail", "random-gail", "tgail"])
def test_quick_training_writes_a_checkpoint_and_resumes(tmp_path: Path, demos: list, variant: str) -> None:
    cfg = _tiny(variant, time_limit=15.0)
    from stable_baselines3 import PPO

    out = tmp_path / variant
    policy = train_gail(demos, cfg, seed=0, out=out)
    meta = json.loads((out / "checkpoint.json").read_text())
    assert meta["algo"] == variant and meta["seed"] == 0 and meta["iterations"] == 2
    assert len(meta["curve"]) == 2 and "torch" in meta["versions"]
    loaded = GAILPolicy.load(out)
    obs = demos[0].observations[0]
    np.testing.assert_allclose(loaded.act(obs), policy.act(obs), atol=1e-6)
    # The kept agent is written as plain weights beside SB3's policy.zip (kept for --resume), and acts as it does.
    assert json.loads((out / "actor.json").read_text())["format"] == "cosurgeon.policy_weights"
    sb3 = PPO.load(out / "policy.zip", device="cpu")
    x = loaded.normalizer(demos[0].observations)
    np.testing.assert_allclose(
        [loaded.act(o) for o in demos[0].observations], sb3.predict(x, deterministic=True)[0], rtol=0, atol=1e-6
    )
    cfg.total_timesteps = 3 * 2 * 150
    train_gail(demos, cfg, seed=0, out=out, resume=True)
    meta = json.loads((out / "checkpoint.json").read_text())
    assert meta["iterations"] == 3 and [r["iteration"] for r in meta["curve"]] == [1, 2, 3]


def test_corrupt_checkpoint_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(CosurgeonError, match="missing"):
        GAILPolicy.load(tmp_path)


def test_tgail_grid_covers_the_tool_yaw(demos: list) -> None:
    sel = TransverseStarts(demos, (-0.09, -0.05, 0.03), (0.09, 0.05, 0.08), grid=(2, 1, 1, 4), stride=1000)
    yaws = sorted({round(c["tip_yaw"], 6) for c in sel.candidates if "grasped" not in c and c["tip_yaw"] != 0.0})
    np.testing.assert_allclose(yaws, np.array([-3, -1, 1, 3]) * np.pi / 8, atol=1e-6)  # bin centres of [-pi/2, pi/2)


def test_argmax_batch_gives_each_parallel_episode_one_of_the_worst_points(demos: list) -> None:
    sel = TransverseStarts(
        demos, (-0.09, -0.05, 0.03), (0.09, 0.05, 0.08), grid=(2, 2, 1), stride=10, rule="argmax-batch", batch=3
    )
    sel.failure[:] = 0.1
    sel.failure[[2, 7, 4]] = [0.9, 0.8, 0.7]
    rng = np.random.default_rng(0)
    sel.begin_iteration(rng)
    assert [sel.sample(rng)[0] for _ in range(4)] == [2, 7, 4, 2]  # the 3 worst, worst first, then around again
    assert list(sel.ranking()[:3]) == [2, 7, 4]
    with pytest.raises(ConfigError, match="tgail_rule"):
        GAILConfig(tgail_rule="best")


def test_gradient_penalty_keeps_the_discriminator_smooth() -> None:
    import torch

    rng = np.random.default_rng(0)
    x = rng.normal(0, 1, (256, 19))
    norms = []
    for penalty in (0.0, 10.0):
        disc = Discriminator(19, 5, (64, 64), 1e-2, seed=0)
        expert = disc.inputs(x, np.full((256, 5), 0.2))
        gen = disc.inputs(x, np.full((256, 5), -0.2))
        update_discriminator(disc, expert, gen, 300, 128, np.random.default_rng(1), grad_penalty=penalty)
        xm = ((expert + gen) / 2).requires_grad_(True)
        (g,) = torch.autograd.grad(disc.net(xm).sum(), xm)
        norms.append(float(g.norm(dim=1).mean()))
    assert norms[1] < 0.5 * norms[0]  # the penalty flattens D between the two classes


def test_train_set_overrides_are_checked() -> None:
    from click.testing import CliRunner

    from cosurgeon.cli.main import app, main

    # The values themselves are read by GAILConfig.with_overrides (tested below); the CLI turns its ConfigError into
    # a usage error on --set, before it reads the demonstrations.
    res = CliRunner().invoke(app, ["train", "gail", "--demos", "x", "--out", "y", "--set", "no_such=1"])
    assert res.exit_code == 2 and "GAILConfig field" in res.output
    for bad in ("n_envs=two", "tgail_rule=best"):  # not of the field's type; a combination the config refuses
        res = CliRunner().invoke(app, ["train", "tgail", "--demos", "x", "--out", "y", "--set", bad])
        assert res.exit_code == 2 and "--set" in res.output, res.output
    assert main(["train", "maxent-irl", "--demos", "x", "--out", "y", "--set", "n_envs=2"]) == 2


def test_compare_trains_the_three_variants_in_parallel_and_plots_fig2(tmp_path: Path) -> None:
    from cosurgeon.cli.main import main

    demos_dir = tmp_path / "demos"
    record_demos(demos_dir, n=2, seed=4)
    out = tmp_path / "fig2"
    assert main(["compare", "--demos", str(demos_dir), "--out", str(out), "--quick", "--workers", "2"]) == 0
    for variant in ("gail", "random-gail", "tgail"):
        meta = json.loads((out / variant / "checkpoint.json").read_text())
        assert meta["algo"] == variant and meta["final"]
    assert (out / "training_curves.png").stat().st_size > 5_000 and (out / "training_curves.svg").is_file()


# ------------------------------------------------------------------------------ the loop's free functions
def test_every_variant_has_a_start_selector(demos: list) -> None:
    from cosurgeon.agents.gail import SELECTORS, VARIANTS, make_selector

    assert set(SELECTORS) == set(VARIANTS)
    kinds = {v: type(make_selector(demos, GAILConfig(variant=v), {"target": "far"})) for v in VARIANTS}
    assert kinds == {"gail": DemoStarts, "random-gail": UniformStarts, "tgail": TransverseStarts}


def test_with_overrides_reads_each_value_as_its_field_type() -> None:
    base = GAILConfig(variant="tgail")
    cfg = base.with_overrides(["tgail_rule=prioritised", "net_arch=64,64", "select_best=false", ("ent_coef", "0.01")])
    assert (cfg.tgail_rule, cfg.net_arch, cfg.select_best, cfg.ent_coef) == ("prioritised", (64, 64), False, 0.01)
    assert cfg.variant == "tgail" and base.tgail_rule == "argmax-batch"  # a copy; the original is unchanged
    assert base.with_overrides(["n_envs=4", "n_envs=2"]).n_envs == 2  # the last one wins
    assert base.with_overrides([]) == base
    for bad, what in [
        ("no_such=1", "GAILConfig field"),
        ("n_envs", "expected KEY=VALUE"),
        ("variant=gail", "GAILConfig field"),
        ("n_envs=two", "'two' is not a valid int"),
        ("select_best=maybe", "is not a valid bool"),
        ("net_arch=64,x", "is not a valid tuple"),
    ]:
        with pytest.raises(ConfigError, match=what) as err:
            base.with_overrides([bad])
        assert "\n" not in str(err.value)
    with pytest.raises(ConfigError, match="tgail_rule"):  # the copy is validated like a new config
        base.with_overrides(["tgail_rule=best"])


class _Corridor(gym.Env[np.ndarray, np.ndarray]):
    """An env whose episodes never end within a rollout; it counts its resets."""

    observation_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def __init__(self) -> None:
        self.resets = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple:
        super().reset(seed=seed)
        self.resets += 1
        return np.zeros(2, np.float32), {}

    def step(self, action: np.ndarray) -> tuple:
        return np.zeros(2, np.float32), 0.0, False, False, {}


def test_every_rollout_starts_fresh_episodes() -> None:
    """The one place the loop leans on SB3 behaviour rather than its documented API (see collect_rollout)."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecEnvWrapper

    from cosurgeon.agents.gail import collect_rollout

    class Tracked(VecEnvWrapper):
        def __init__(self, venv: DummyVecEnv) -> None:
            super().__init__(venv)
            self.finished: list[tuple[int, bool]] = [(3, True)]

        def reset(self) -> np.ndarray:
            return self.venv.reset()

        def step_wait(self) -> tuple:
            return self.venv.step_wait()

    corridors = [_Corridor(), _Corridor()]
    env = Tracked(DummyVecEnv([lambda c=c: c for c in corridors]))
    model = PPO("MlpPolicy", env, n_steps=8, batch_size=8, n_epochs=1, seed=0, device="cpu")
    for k in (1, 2, 3):
        rollout = collect_rollout(model, env)
        assert [c.resets for c in corridors] == [k, k]  # one reset per rollout, although no episode ended
        assert model.rollout_buffer.episode_starts[0].all()  # so the rollout begins with fresh episodes
        assert model.num_timesteps == k * 16  # the run's total, as the saved zip reports it
        assert rollout.obs.shape == (16, 2) and rollout.actions.shape == (16, 1)
        assert rollout.finished == ([(3, True)] if k == 1 else []) and env.finished == []


def test_the_loop_touches_no_private_attribute_of_sb3() -> None:
    import ast
    import importlib
    import inspect
    import pkgutil

    import cosurgeon.agents.gail as gail

    modules = [gail] + [
        importlib.import_module(f"{gail.__name__}.{m.name}") for m in pkgutil.iter_modules(gail.__path__)
    ]
    assert len(modules) > 5  # the package and its modules, every one of them read
    private = sorted(
        {
            f"{module.__name__}: {ast.unparse(n.value)}.{n.attr}"
            for module in modules
            for n in ast.walk(ast.parse(inspect.getsource(module)))
            if isinstance(n, ast.Attribute)
            and n.attr.startswith("_")
            and not n.attr.startswith("__")
            and ast.unparse(n.value) not in ("self", "cls")
        }
    )
    assert private == [], private


def test_a_checkpoint_of_another_format_is_refused_in_one_line(tmp_path: Path, demos: list) -> None:
    from cosurgeon.agents.gail import CHECKPOINT_FORMAT, check_checkpoint_format, read_training_state

    check_checkpoint_format({"format": CHECKPOINT_FORMAT}, "x")
    check_checkpoint_format({}, "x")  # written before the tag existed: the same layout
    with pytest.raises(CosurgeonError, match=r"format 'cosurgeon.gail/9' is not 'cosurgeon.gail/1'.*retrain") as err:
        check_checkpoint_format({"format": "cosurgeon.gail/9"}, "x/checkpoint.json")
    assert "\n" not in str(err.value) and str(err.value).startswith("x/checkpoint.json: ")

    cfg = _tiny("gail", iterations=1, bc_epochs=1)
    out = tmp_path / "run"
    train_gail(demos, cfg, seed=0, out=out)
    for name in ("checkpoint.json", "state.json"):
        assert json.loads((out / name).read_text())["format"] == CHECKPOINT_FORMAT
    assert read_training_state(out) is not None
    GAILPolicy.load(out)
    meta = json.loads((out / "checkpoint.json").read_text())
    (out / "checkpoint.json").write_text(json.dumps({**meta, "format": "cosurgeon.gail/9"}))
    with pytest.raises(CosurgeonError, match=r"cosurgeon\.gail/9") as err:
        GAILPolicy.load(out)
    assert "\n" not in str(err.value)
    with pytest.raises(CosurgeonError, match=r"cosurgeon\.gail/9"):
        train_gail(demos, cfg, seed=0, out=out, resume=True)
    (out / "checkpoint.json").write_text(json.dumps(meta))
    state = json.loads((out / "state.json").read_text())
    (out / "state.json").write_text(json.dumps({**state, "format": "other/1"}))
    with pytest.raises(CosurgeonError, match=r"state.json: checkpoint format 'other/1'"):
        read_training_state(out)


# ------------------------------------------------------------------------------------- late-collapse remedies
def test_remedy_settings_are_checked_and_parsed() -> None:
    with pytest.raises(ConfigError, match="disc_replay"):
        GAILConfig(disc_replay=-1)
    with pytest.raises(ConfigError, match="target_kl"):
        GAILConfig(target_kl=0.0)
    cfg = GAILConfig(variant="tgail").with_overrides(["disc_replay=4", "reward_norm=true", "target_kl=0.02"])
    assert (cfg.disc_replay, cfg.reward_norm, cfg.target_kl) == (4, True, 0.02)
    assert GAILConfig(target_kl=0.02).with_overrides(["target_kl=none"]).target_kl is None
    base = GAILConfig()
    assert (base.disc_replay, base.reward_norm, base.target_kl) == (0, False, None)  # off: the shipped agents


def test_discriminator_replay_keeps_the_last_iterations_generator_pairs() -> None:
    from cosurgeon.agents.gail import Rollout, discriminator_step

    disc = Discriminator(3, 5, (8,), 1e-3, seed=0)
    expert = disc.inputs(np.zeros((16, 3)), np.zeros((16, 5)))
    cfg = GAILConfig(disc_replay=2, disc_updates=1, disc_batch=4)
    replay: list = []
    rng = np.random.default_rng(0)
    for k in range(4):
        rollout = Rollout(np.full((10, 3), float(k), np.float32), np.zeros((10, 5), np.float32), [(0, k % 2 == 0)])
        discriminator_step(disc, expert, rollout, cfg, rng, replay)
    # The last two iterations' batches (10 pairs, plus the absorbing pair of a successful episode), newest last.
    assert len(replay) == 2
    assert [float(b[0, 0]) for b in replay] == [2.0, 3.0]
    assert [b.shape[0] for b in replay] == [11, 10]
    off: list = []
    discriminator_step(disc, expert, rollout, GAILConfig(disc_updates=1, disc_batch=4), rng, off)
    assert off == []  # disc_replay=0 keeps nothing


def test_remedies_reach_ppo_and_the_reward(tmp_path: Path, demos: list) -> None:
    """Training runs with all three remedies on: target_kl reaches PPO, and the settings are recorded."""
    cfg = _tiny("tgail", eval_every=2, disc_replay=1, reward_norm=True, target_kl=0.01)
    from stable_baselines3 import PPO

    train_gail(demos, cfg, seed=0, out=tmp_path / "r")
    model = PPO.load(tmp_path / "r" / "model.zip", device="cpu")
    assert model.target_kl == 0.01
    meta = json.loads((tmp_path / "r" / "checkpoint.json").read_text())
    assert meta["config"]["reward_norm"] is True and meta["config"]["disc_replay"] == 1
    assert len(meta["curve"]) == 1 and math.isfinite(meta["curve"][0]["disc_loss"])
