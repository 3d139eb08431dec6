"""The Policy protocol shared by the scripted expert and every learned agent, and the scene hook of the
obstacle-aware ones."""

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
