"""The adversary: :class:`Discriminator` ``D(s, a)``, its update (:func:`update_discriminator`,
:func:`discriminator_step`) and the ``VecEnvWrapper`` that pays the generator its reward.

Its input batches are PyTorch tensors, ``Any`` in the signatures here: PyTorch is imported lazily
(:mod:`cosurgeon.agents.gail.lazy`).
"""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from cosurgeon.agents.gail.config import REWARD_FORMS, GAILConfig
from cosurgeon.agents.gail.lazy import torch as _torch
from cosurgeon.agents.gail.rollout import Rollout
from cosurgeon.errors import ConfigError, optional_imports

__all__ = ["Discriminator", "discriminator_step", "expert_inputs", "update_discriminator"]


def _mlp(torch: Any, sizes: Sequence[int]) -> Any:
    layers: list[Any] = []
    for a, b in itertools.pairwise(sizes[:-1]):
        layers += [torch.nn.Linear(a, b), torch.nn.Tanh()]
    layers.append(torch.nn.Linear(sizes[-2], sizes[-1]))
    return torch.nn.Sequential(*layers)


class Discriminator:
    """``D(s, a)``: an MLP on (normalised observation, action, absorbing flag) giving the expert logit."""

    def __init__(
        self, obs_dim: int, act_dim: int, hidden: Sequence[int], lr: float, seed: int, reward_form: str = "gail"
    ) -> None:
        if reward_form not in REWARD_FORMS:
            raise ConfigError(f"reward_form must be one of {', '.join(REWARD_FORMS)}, not {reward_form!r}")
        torch = _torch()
        torch.manual_seed(seed)
        self.torch = torch
        self.reward_form = reward_form
        self.net = _mlp(torch, [obs_dim + act_dim + 1, *hidden, 1])
        self.opt = torch.optim.Adam(self.net.parameters(), lr=lr)
        self.obs_dim, self.act_dim = obs_dim, act_dim

    def inputs(self, obs: NDArray[np.floating], act: NDArray[np.floating], absorbing: float = 0.0) -> Any:
        """Network input batch from (N, obs_dim) observations and (N, act_dim) actions."""
        n = obs.shape[0]
        x = np.concatenate([obs, np.clip(act, -1, 1), np.full((n, 1), absorbing)], axis=1)
        return self.torch.as_tensor(x, dtype=self.torch.float32)

    def absorbing(self, n: int = 1) -> Any:
        """The absorbing pair, repeated n times."""
        x = np.zeros((n, self.obs_dim + self.act_dim + 1), dtype=np.float32)
        x[:, -1] = 1.0
        return self.torch.as_tensor(x)

    def reward(self, x: Any) -> NDArray[np.float64]:
        """The generator's reward for an input batch: ``-log(1 - D) = softplus(logit)`` (``reward_form="gail"``) or
        ``log D - log(1 - D) = logit`` (``"logit"``)."""
        with self.torch.no_grad():
            logit = self.net(x)
            out = self.torch.nn.functional.softplus(logit) if self.reward_form == "gail" else logit
            r: NDArray[np.float64] = out.squeeze(-1).double().numpy()
        return r


def update_discriminator(
    disc: Discriminator,
    expert: Any,
    generator: Any,
    updates: int,
    batch: int,
    rng: np.random.Generator,
    grad_penalty: float = 0.0,
) -> dict[str, float]:
    """Binary cross-entropy steps: expert inputs labelled 1, generator inputs 0.

    With ``grad_penalty > 0`` each step adds ``grad_penalty * E ||grad_x logit(x)||^2`` at random points ``x``
    on the segments between the expert and generator minibatch inputs (a zero-centred gradient penalty).

    Args:
        disc: the discriminator.
        expert, generator: input tensors (N, obs_dim + act_dim + 1) from :meth:`Discriminator.inputs`.
        updates: minibatch steps.
        batch: minibatch size per class.
        rng: minibatch sampling.

    Returns:
        Mean loss, and the mean expert / generator probabilities in the last minibatch.
    """
    torch = disc.torch
    bce = torch.nn.functional.binary_cross_entropy_with_logits
    losses = []
    pe = pg = 0.0
    for _ in range(updates):
        ie = rng.integers(0, expert.shape[0], batch)
        ig = rng.integers(0, generator.shape[0], batch)
        xe, xg = expert[ie], generator[ig]
        le, lg = disc.net(xe), disc.net(xg)
        loss = bce(le, torch.ones_like(le)) + bce(lg, torch.zeros_like(lg))
        if grad_penalty > 0:
            u = torch.rand(batch, 1)
            xm = (u * xe + (1 - u) * xg).requires_grad_(True)
            (grad,) = torch.autograd.grad(disc.net(xm).sum(), xm, create_graph=True)
            loss = loss + grad_penalty * (grad**2).sum(-1).mean()
        disc.opt.zero_grad()
        loss.backward()
        disc.opt.step()
        losses.append(float(loss.detach()))
        pe, pg = float(torch.sigmoid(le).mean().detach()), float(torch.sigmoid(lg).mean().detach())
    return {"disc_loss": float(np.mean(losses)), "d_expert": pe, "d_generator": pg}


#: Events that :attr:`GAILConfig.contact_penalty` penalises.
_CONTACT_EVENTS = frozenset({"collision", "obstacle_contact"})


def _vec_reward_wrapper() -> type:
    with optional_imports("learn", what="GAIL training"):
        from stable_baselines3.common.vec_env import VecEnvWrapper

    class DiscriminatorReward(VecEnvWrapper):
        """Replaces the env reward with the discriminator's (``-log(1 - D(s, a))`` by default, see
        :attr:`GAILConfig.reward_form`) plus the absorbing-state bonus on termination."""

        def __init__(
            self, venv: Any, disc: Discriminator, gamma: float, contact_penalty: float = 0.0, clean: bool = False
        ) -> None:
            super().__init__(venv)
            self.disc, self.gamma, self.contact_penalty = disc, gamma, float(contact_penalty)
            #: A finished episode succeeded only without a failure event on the way (``GAILConfig.success="clean"``).
            self.clean = bool(clean)
            self._failed = np.zeros(venv.num_envs, dtype=bool)
            self._obs: Any = None
            self._act: NDArray[np.float32] | None = None
            self.finished: list[tuple[int, bool]] = []  # (start id, success) of episodes that ended
            self.terminal_pairs: list[NDArray[np.float32]] = []

        def reset(self) -> Any:
            self._obs = self.venv.reset()
            return self._obs

        def step_async(self, actions: Any) -> None:
            self._act = np.asarray(actions, dtype=np.float32)
            self.venv.step_async(actions)

        def step_wait(self) -> Any:
            obs, _, dones, infos = self.venv.step_wait()
            assert self._obs is not None and self._act is not None
            r = self.disc.reward(self.disc.inputs(self._obs, self._act))
            absorbing = float(self.disc.reward(self.disc.absorbing())[0])
            for i, (done, info) in enumerate(zip(dones, infos, strict=True)):
                if self.contact_penalty and any(e["kind"] in _CONTACT_EVENTS for e in info.get("events", ())):
                    r[i] -= self.contact_penalty
                if info.get("failure"):
                    self._failed[i] = True
                if done:
                    success = bool(info.get("is_success", False)) and not (self.clean and self._failed[i])
                    self._failed[i] = False
                    self.finished.append((int(info.get("start_id", -1)), success))
                    if not info.get("TimeLimit.truncated", False):  # terminated: success (or a failure stop)
                        r[i] += self.gamma / (1.0 - self.gamma) * absorbing
            self._obs = obs
            return obs, r.astype(np.float32), dones, infos

    return DiscriminatorReward


def expert_inputs(disc: Discriminator, obs: NDArray[np.float32], act: NDArray[np.float32], n_demos: int) -> Any:
    """The discriminator's expert batch: every demonstrated (mapped observation, action) pair, plus one absorbing
    pair per demonstration (each ends in success)."""
    return disc.torch.cat([disc.inputs(obs, act), disc.absorbing(n_demos)])


def discriminator_step(
    disc: Discriminator,
    expert: Any,
    rollout: Rollout,
    config: GAILConfig,
    rng: np.random.Generator,
    replay: list[Any] | None = None,
) -> dict[str, float]:
    """The discriminator update of an iteration: :func:`update_discriminator` between ``expert`` (from
    :func:`expert_inputs`) and the rollout's pairs plus one absorbing pair per successful episode.

    With ``config.disc_replay > 0``, ``replay`` (a list the caller keeps between iterations) holds the generator
    batches of the last ``disc_replay`` iterations; they join this one's, and this one's joins the list."""
    generator = disc.inputs(rollout.obs, rollout.actions)
    if rollout.successes:
        generator = disc.torch.cat([generator, disc.absorbing(rollout.successes)])
    if config.disc_replay and replay is not None:
        current = generator
        generator = disc.torch.cat([current, *replay])
        replay.append(current)
        del replay[: max(0, len(replay) - config.disc_replay)]
    return update_discriminator(
        disc, expert, generator, config.disc_updates, config.disc_batch, rng, config.disc_grad_penalty
    )
