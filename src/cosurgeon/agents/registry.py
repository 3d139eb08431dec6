"""``load_policy``: any trained agent from its checkpoint directory, or a shipped agent by name."""

from __future__ import annotations

import functools
import importlib
import json
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from cosurgeon.agents.policy import Policy, tell_scene
from cosurgeon.agents.weights import file_stamp
from cosurgeon.errors import CosurgeonError

__all__ = [
    "PAPER_AGENTS",
    "PER_TARGET",
    "PRETRAINED_DIR",
    "SCENE_AWARE",
    "SHIPPED",
    "GoalDispatchPolicy",
    "SceneDispatchPolicy",
    "StepBudget",
    "at_loop_rate",
    "goal_dispatch",
    "load_policy",
    "resolve_agent",
    "shared_control_agent",
]

#: Names of the agents shipped inside the package (``cosurgeon/agents/pretrained/NAME``).
#:
#: - ``tgail`` is the agent the studies use: tGAIL, goal-conditioned (one agent for both pegs: the goal is in the
#:   observation), trained at the shared-control loop's rate (50 Hz ticks, each decision held for five:
#:   ``PegTransferEnv(decision_ticks=5)``) on demonstrations to both pegs from random starts.
#: - ``maxent-irl``, ``gail``, ``random-gail`` and ``tgail-paper`` are the paper's four learners as the paper trains
#:   them: 10 demonstrations to the far peg from one shared start, in the 10 Hz env, for the generalisation test
#:   (Fig. 4) and the training curves (Fig. 2). ``tgail-close`` is ``tgail-paper``'s procedure on demonstrations to the
#:   close peg (the per-peg pair ``tgail-paper`` stands for in shared control, :data:`PER_TARGET`).
#: - ``tgail-obstacle`` is the obstacle-aware ablation: tGAIL on version 2 observations (with the obstacle's pose),
#:   from demonstrations that detour around a physical obstacle at randomised poses (``docs/learning.md``).
SHIPPED: tuple[str, ...] = (
    "tgail",
    "maxent-irl",
    "gail",
    "random-gail",
    "tgail-paper",
    "tgail-close",
    "tgail-obstacle",
)
PRETRAINED_DIR = Path(__file__).parent / "pretrained"

#: The shipped agent that stands for each of the paper's learners in the paper's comparisons (Fig. 4, the sweep's
#: reference): the learner's name, except tGAIL, whose paper-configured agent is ``tgail-paper``.
PAPER_AGENTS: dict[str, str] = {
    "maxent-irl": "maxent-irl",
    "gail": "gail",
    "random-gail": "random-gail",
    "tgail": "tgail-paper",
}

#: Shipped names that, in shared control (:func:`shared_control_agent`), stand for one agent per goal peg: each of
#: them was trained for one peg. ``"tgail-paper"`` there is the :class:`GoalDispatchPolicy`
#: ``"tgail-paper+tgail-close"`` (the agent pair of the studies before the goal-conditioned ``tgail``);
#: :func:`load_policy` still gives the far-peg agent alone.
PER_TARGET: dict[str, tuple[str, ...]] = {"tgail-paper": ("tgail-paper", "tgail-close")}

#: Shipped names that, in shared control, stand for an obstacle-aware agent and the agent it falls back on:
#: ``(aware, plain)``. At the aware agent's goal peg (the far one) it acts when the scene has the physical obstacle,
#: and ``plain`` acts otherwise and at the other peg (:class:`SceneDispatchPolicy` inside a
#: :class:`GoalDispatchPolicy`). So ``"tgail-obstacle"`` in a study differs from ``"tgail"`` only in the far-peg
#: trials with the physical obstacle.
SCENE_AWARE: dict[str, tuple[str, str]] = {"tgail-obstacle": ("tgail-obstacle", "tgail")}


def _load_gail(path: Path) -> Policy:
    from cosurgeon.agents.gail import GAILPolicy

    return GAILPolicy.load(path)


def _load_maxent(path: Path) -> Policy:
    module = importlib.import_module("cosurgeon.agents.maxent_irl")
    policy: Policy = module.MaxEntIRLPolicy.load(path)
    return policy


_LOADERS: dict[str, Callable[[Path], Policy]] = {
    "gail": _load_gail,
    "random-gail": _load_gail,
    "tgail": _load_gail,
    "maxent-irl": _load_maxent,
}


def resolve_agent(path_or_name: str | Path) -> Path:
    """The checkpoint directory for a shipped agent's name or a path."""
    p = Path(path_or_name)
    if str(path_or_name) in SHIPPED and not p.exists():
        p = PRETRAINED_DIR / str(path_or_name)
        if not (p / "checkpoint.json").is_file():
            raise CosurgeonError(
                f"the shipped agent {path_or_name!r} is not in this build; train it with "
                f"`cosurgeon train {_learner_of(str(path_or_name))} --demos DEMOS --out DIR` and pass DIR "
                "(scripts/train-shipped-agents.sh has the exact commands)"
            )
    return p


def _learner_of(name: str) -> str:
    """The learner that trains a shipped agent (``tgail-paper`` -> ``tgail``)."""
    for suffix in ("-close", "-paper", "-obstacle"):
        name = name.removesuffix(suffix)
    return name


def load_policy(path_or_name: str | Path) -> Policy:
    """Load a trained agent.

    A GAIL-family checkpoint is read from its plain weights (``actor.npz``, ``actor.json``) and JSON files, never
    from SB3's pickled zip; the files are read once per process, and every call returns a new policy object.

    Args:
        path_or_name: a checkpoint directory (it holds ``checkpoint.json``), one of :data:`SHIPPED`, or ``"expert"``
            for the scripted expert (default scene).

    Raises:
        UnsafeCheckpointError: the checkpoint could only be loaded by unpickling (an SB3 zip and no plain weights,
            or pickled arrays); the message names the conversion command for a checkpoint you trust.
        CosurgeonError: the checkpoint is missing, corrupt or of an unknown algorithm.
    """
    if str(path_or_name) == "expert":
        from cosurgeon.experts.scripted import ScriptedExpert

        return ScriptedExpert()
    p = resolve_agent(path_or_name)
    meta_file = p / "checkpoint.json"
    try:
        stamp = file_stamp(meta_file)
    except (FileNotFoundError, NotADirectoryError):
        raise CosurgeonError(
            f"no checkpoint at {p} (missing checkpoint.json); pass a directory written by "
            "`cosurgeon train` or a shipped agent name: " + ", ".join(SHIPPED)
        ) from None
    algo = _algo(str(meta_file), stamp)
    loader = _LOADERS.get(algo)
    if loader is None:
        raise CosurgeonError(f"{meta_file}: unknown algorithm {algo!r}; known: {', '.join(_LOADERS)}")
    return loader(p)


@functools.lru_cache(maxsize=64)
def _algo(meta_file: str, stamp: tuple[int, int, int]) -> str:
    """The ``algo`` of a ``checkpoint.json``, cached per process on the file's version (``file_stamp``)."""
    try:
        return str(json.loads(Path(meta_file).read_text())["algo"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise CosurgeonError(f"{meta_file} is corrupt ({exc}); train the agent again") from None


class GoalDispatchPolicy:
    """Several agents, each trained for one goal peg, behind one Policy: each observation goes to the agent whose
    training goal is nearest the observed goal peg (``goal_pos`` of the observation).

    Args:
        agents: ``(goal_position, policy)`` pairs; goal positions in the world [m].
        name: what the agent is called in records and messages (default: ``"dispatch"`` with the agent count).

    Example:
        >>> import numpy as np
        >>> class Const:
        ...     stateless = True
        ...     def __init__(self, v): self.v = v
        ...     def reset(self): pass
        ...     def act(self, obs): return np.full(5, self.v, dtype=np.float32)
        >>> from cosurgeon.envs.observation import OBS_LAYOUT
        >>> agent = GoalDispatchPolicy([((0.03, 0.0, 0.0), Const(0.5)), ((-0.03, 0.0, 0.0), Const(-0.5))], "two")
        >>> obs = np.zeros(19, dtype=np.float32); obs[OBS_LAYOUT["goal_pos"]] = (-0.028, 0.001, 0.0)
        >>> float(agent.act(obs)[0]), agent.stateless, agent
        (-0.5, True, GoalDispatchPolicy('two', 2 agents))
    """

    def __init__(self, agents: Sequence[tuple[Sequence[float], Policy]], name: str | None = None) -> None:
        if not agents:
            raise CosurgeonError("GoalDispatchPolicy needs at least one agent")
        self.goals = np.array([np.asarray(g, dtype=float) for g, _ in agents])
        if self.goals.shape != (len(agents), 3):
            raise CosurgeonError(f"goal positions must be (x, y, z) [m], got shape {self.goals.shape[1:]}")
        self.agents: list[Policy] = [a for _, a in agents]
        self.name = name or f"dispatch of {len(self.agents)}"
        #: Stateless when every agent is: the dispatch itself keeps no state.
        self.stateless: bool = all(a.stateless for a in self.agents)
        from cosurgeon.envs.observation import OBS_LAYOUT

        self._goal_slice = OBS_LAYOUT["goal_pos"]
        # The last goal seen and its agent: the goal peg is fixed within a trial, so the choice is made once per
        # goal (one tuple, so that a rollout thread sharing this stateless policy reads a consistent pair).
        self._last: tuple[bytes | None, int] = (None, -1)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, {len(self.agents)} agents)"

    def reset(self) -> None:
        """Reset every agent."""
        for a in self.agents:
            a.reset()

    def set_scene(self, obstacle: str, pose: tuple[ArrayLike, float] | None) -> None:
        """Pass the scene on to every agent (:func:`~cosurgeon.agents.policy.tell_scene`)."""
        for a in self.agents:
            tell_scene(a, obstacle, pose)

    def agent_for(self, obs: NDArray[np.floating]) -> int:
        """Index into :attr:`agents` of the agent trained for the goal peg that ``obs`` shows."""
        goal = np.asarray(obs, dtype=float)[self._goal_slice]
        key = goal.tobytes()
        last = self._last
        if last[0] == key:
            return last[1]
        index = int(np.argmin(np.linalg.norm(self.goals - goal, axis=1)))
        self._last = (key, index)
        return index

    def act(self, obs: NDArray[np.floating]) -> NDArray[np.float32]:
        """The action of the agent trained for the observed goal peg."""
        return self.agents[self.agent_for(obs)].act(obs)


class SceneDispatchPolicy:
    """One agent per obstacle kind behind one Policy: :meth:`set_scene` (called by the trial loop through
    :func:`~cosurgeon.agents.policy.tell_scene`) picks the agent for the scene's obstacle, or ``default``.

    Args:
        by_obstacle: obstacle kind (``"physical"``, ``"visual"``) -> the agent for scenes with it.
        default: the agent for every other scene (and before the first :meth:`set_scene`).
        name: what the agent is called in records.
    """

    def __init__(self, by_obstacle: dict[str, Policy], default: Policy, name: str) -> None:
        self.by_obstacle, self.default, self.name = dict(by_obstacle), default, name
        self.stateless: bool = default.stateless and all(a.stateless for a in self.by_obstacle.values())
        self.current: Policy = default

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"

    def reset(self) -> None:
        """Reset every agent."""
        self.default.reset()
        for a in self.by_obstacle.values():
            a.reset()

    def set_scene(self, obstacle: str, pose: tuple[ArrayLike, float] | None) -> None:
        """Choose the agent for ``obstacle`` and pass it the scene."""
        self.current = self.by_obstacle.get(obstacle, self.default)
        tell_scene(self.current, obstacle, pose)

    def act(self, obs: NDArray[np.floating]) -> NDArray[np.float32]:
        """The chosen agent's action."""
        return self.current.act(obs)


def _trained_target(path: Path) -> str:
    meta_file = path / "checkpoint.json"
    try:
        stamp = file_stamp(meta_file)
    except (FileNotFoundError, NotADirectoryError):
        raise CosurgeonError(f"no checkpoint at {path} (missing checkpoint.json)") from None
    return _target_of(str(meta_file), stamp)


@functools.lru_cache(maxsize=64)
def _target_of(meta_file: str, stamp: tuple[int, int, int]) -> str:
    """The target peg a ``checkpoint.json`` records, cached per process on the file's version (``file_stamp``)."""
    path = Path(meta_file).parent
    try:
        meta = json.loads(Path(meta_file).read_text())
        target = meta.get("env", {}).get("target") or meta.get("config", {}).get("target")
    except (OSError, ValueError, AttributeError) as exc:
        raise CosurgeonError(f"{meta_file} is corrupt ({exc}); train the agent again") from None
    if target not in ("close", "far", "random"):
        raise CosurgeonError(f"{path}: the checkpoint does not record its target peg; pass a single agent instead")
    return str(target)


def goal_dispatch(
    specs: Sequence[str], name: str | None = None, config: StepBudget | None = None
) -> GoalDispatchPolicy:
    """A :class:`GoalDispatchPolicy` over checkpoints or shipped names, each at the goal peg it was trained for;
    named ``"A+B"`` after its parts unless ``name`` is given. With ``config`` (a loop), each part acts at its trained
    rate in that loop (:func:`at_loop_rate`)."""
    pairs = []
    for spec in specs:
        target = _trained_target(resolve_agent(spec))
        if target == "random":
            raise CosurgeonError(
                f"{spec} is goal-conditioned (trained for both pegs): use it alone, not in an A+B pair"
            )
        pairs.append((_goal_of_target(target), at_loop_rate(load_policy(spec), config)))
    return GoalDispatchPolicy(pairs, name or "+".join(specs))


def at_loop_rate(agent: Policy, config: StepBudget | None) -> Policy:
    """``agent`` as the shared-control loop of ``config`` runs it: an agent trained at the loop's rate with an action
    held over ``decision_ticks`` ticks (its ``rate``, :attr:`~cosurgeon.agents.gail.GAILPolicy.rate`) decides every
    ``decision_ticks * control_dt`` seconds inside the loop, its command held in between
    (:class:`~cosurgeon.envs.policy.HeldPolicy`); any other agent (the paper's, trained at 10 Hz, the scripted
    expert) is returned as it is and asked every tick, as before.

    Raises:
        CosurgeonError: the agent's decision period is not a whole number of the loop's ticks.
    """
    rate = getattr(agent, "rate", None) or {}
    ticks = rate.get("decision_ticks")
    if config is None or not ticks:
        return agent
    from cosurgeon.envs.policy import HeldPolicy

    period = float(rate.get("control_dt", config.control_dt)) * int(ticks)
    n = period / config.control_dt
    if abs(n - round(n)) > 1e-6 or round(n) < 1:
        raise CosurgeonError(
            f"the agent decides every {period:g} s, not a whole number of the loop's {config.control_dt:g} s ticks; "
            "run the loop at a period that divides it (--set control_dt=...) or train the agent at the loop's rate"
        )
    return HeldPolicy(agent, round(n))


@functools.cache
def _goal_of_target(target: str) -> tuple[float, ...]:
    """The goal-peg position [m] that observations show for ``target``."""
    from cosurgeon.envs.peg_transfer import OBS_LAYOUT, PegTransferEnv

    env = PegTransferEnv(target=target)
    goal = env.reset(seed=0)[0][OBS_LAYOUT["goal_pos"]]
    env.close()
    return tuple(float(v) for v in goal)


class StepBudget(Protocol):
    """The shared-control loop's motion budget that an agent's step sizes are matched to; a
    :class:`~cosurgeon.control.controller.SharedControlConfig` is one (this module does not import the controller)."""

    @property
    def max_speed(self) -> float:
        """Top tool-tip speed [m/s]."""
        ...

    @property
    def control_dt(self) -> float:
        """Control period [s]."""
        ...


def shared_control_agent(spec: str, config: StepBudget) -> Policy:
    """A fresh agent for shared-control trials with ``config`` (a
    :class:`~cosurgeon.control.controller.SharedControlConfig`, or anything with its ``max_speed`` [m/s] and
    ``control_dt`` [s]).

    - ``"expert"`` is the obstacle-unaware scripted expert with its step sizes matched to the shared-control period:
      it stands in for an agent trained without obstacles.
    - ``"A+B"`` joins agents trained for different goal pegs: a :class:`GoalDispatchPolicy` named ``"A+B"``.
    - A name of :data:`PER_TARGET` (``"tgail-paper"``) is its per-target pair, exactly as if
      ``"tgail-paper+tgail-close"`` had been given: the returned :class:`GoalDispatchPolicy` is named so.
    - A name of :data:`SCENE_AWARE` (``"tgail-obstacle"``) is a :class:`GoalDispatchPolicy` whose far-peg agent is a
      :class:`SceneDispatchPolicy` (the obstacle-aware agent at the physical obstacle, the plain one elsewhere),
      named ``"tgail-obstacle|tgail+tgail"``.
    - An agent trained at the loop's rate (the goal-conditioned ``tgail``) decides every ``decision_ticks`` ticks,
      its command held in between (:func:`at_loop_rate`); the paper's agents are asked every tick.
    - Anything else goes to :func:`load_policy` (a checkpoint directory or a shipped agent's name).

    Module-level, so ``functools.partial(shared_control_agent, spec)`` can be sent to worker processes.
    """
    if "+" in spec:
        return goal_dispatch(spec.split("+"), config=config)
    if spec in PER_TARGET and not Path(spec).exists():
        return goal_dispatch(PER_TARGET[spec], config=config)
    if spec in SCENE_AWARE and not Path(spec).exists():
        aware, plain = SCENE_AWARE[spec]
        aware_target = _trained_target(resolve_agent(aware))
        plain_agent = at_loop_rate(load_policy(plain), config)
        scene = SceneDispatchPolicy(
            {"physical": at_loop_rate(load_policy(aware), config)}, plain_agent, f"{aware}|{plain}"
        )
        other = "close" if aware_target == "far" else "far"
        pairs: list[tuple[Sequence[float], Policy]] = [
            (_goal_of_target(aware_target), scene),
            (_goal_of_target(other), plain_agent),
        ]
        return GoalDispatchPolicy(pairs, f"{scene.name}+{plain}")
    if spec == "expert":
        import math

        from cosurgeon.experts.scripted import ScriptedExpert

        return ScriptedExpert(
            obstacle="none",
            max_step=config.max_speed * config.control_dt,
            max_yaw_step=math.pi / 2 * config.control_dt,
        )
    return at_loop_rate(load_policy(spec), config)
