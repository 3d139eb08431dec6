"""The Policy protocol shared by the scripted expert and every learned agent, the scene hook of the
obstacle-aware ones, and :class:`HeldPolicy` (an agent that decides every few control ticks)."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import ArrayLike, NDArray


@runtime_checkable
class Policy(Protocol):
    """Maps a ``cosurgeon/PegTransfer-v0`` observation (19,) to an action (5,) in [-1, 1].

    ``reset()`` is called at the start of every episode, before the first ``act``. ``stateless`` says whether ``act``
    depends on the observation alone: shared control then reuses the live policy for its reference-path rollouts
    instead of deep-copying it. Every policy declares it, usually as a class attribute (``stateless = True`` or
    ``False``); a policy with per-episode state (a latched waypoint, a phase) must say ``False``.
    """

    @property
    def stateless(self) -> bool:
        """Whether ``act`` depends on the observation alone (no state kept between calls)."""
        ...

    def reset(self) -> None:
        """Forget any per-episode state."""
        ...

    def act(self, obs: NDArray[np.floating]) -> NDArray[np.float32]:
        """The action for observation ``obs``."""
        ...


def tell_scene(agent: Policy, obstacle: str, pose: tuple[ArrayLike, float] | None) -> None:
    """Tell ``agent`` where the obstacle stands, if it asks (an obstacle-aware agent has ``set_scene``).

    The shared-control loop calls this once per trial, before the first ``act``: its observations are version 1
    (19,), so an agent trained on version 2 observations (with the obstacle) needs the obstacle's pose from the scene.
    Wrappers (goal dispatch, speed scaling) pass it on. Other agents are left alone.

    Args:
        agent: any :class:`Policy`.
        obstacle: ``"none"``, ``"visual"`` or ``"physical"``.
        pose: (base centre (3,) [m], yaw [rad]) of the obstacle, or None.
    """
    hook = getattr(agent, "set_scene", None)
    if callable(hook):
        hook(obstacle, pose)


class HeldPolicy:
    """``agent`` asked for an action every ``ticks`` calls of :meth:`act`, its last action repeated in between.

    An agent trained at 10 Hz acts at its trained rate inside the 50 Hz shared-control loop with ``ticks=5``: it
    decides on the first tick of every five and its command is held for the other four (docs/learning.md, "Why the
    loop breaks them"). ``ticks=1`` asks the agent every call. The hold counts calls, so it is state: the wrapper is
    never ``stateless`` and the loop's reference-path planner rolls out a copy of it (the path is then the held
    agent's, too). :meth:`reset` starts a new hold cycle. The scene (:func:`tell_scene`) is passed on.

    Args:
        agent: any :class:`Policy`.
        ticks: calls per decision, >= 1.

    Example:
        >>> import numpy as np
        >>> class Count:
        ...     stateless = True
        ...     n = 0
        ...     def reset(self): pass
        ...     def act(self, obs):
        ...         self.n += 1
        ...         return np.full(5, self.n, dtype=np.float32)
        >>> held = HeldPolicy(Count(), 3)
        >>> held.reset()
        >>> [float(held.act(np.zeros(19))[0]) for _ in range(7)]
        [1.0, 1.0, 1.0, 2.0, 2.0, 2.0, 3.0]
    """

    stateless = False

    def __init__(self, agent: Policy, ticks: int) -> None:
        from cosurgeon.errors import ConfigError

        if isinstance(ticks, bool) or not isinstance(ticks, int) or ticks < 1:
            raise ConfigError(f"ticks must be a whole number >= 1 (calls per decision), got {ticks!r}")
        self.agent, self.ticks = agent, ticks
        self._calls = 0
        self._action: NDArray[np.float32] | None = None

    def __repr__(self) -> str:
        return f"HeldPolicy({self.agent!r}, ticks={self.ticks})"

    def reset(self) -> None:
        """Reset the agent and start a new hold cycle (the next call asks the agent)."""
        self.agent.reset()
        self._calls = 0
        self._action = None

    def set_scene(self, obstacle: str, pose: tuple[ArrayLike, float] | None) -> None:
        """Pass the scene on to the agent."""
        tell_scene(self.agent, obstacle, pose)

    def act(self, obs: NDArray[np.floating]) -> NDArray[np.float32]:
        """The agent's action for ``obs`` on every ``ticks``-th call from the first, else the last one again."""
        if self._action is None or self._calls % self.ticks == 0:
            self._action = np.asarray(self.agent.act(obs), dtype=np.float32)
        self._calls += 1
        return self._action.copy()
