"""The Policy protocol, as the agents see it: defined with the environment whose observations and actions it maps
(:mod:`cosurgeon.envs.policy`), and re-exported here for the learners."""

from __future__ import annotations

from cosurgeon.envs.policy import Policy, tell_scene

__all__ = ["Policy", "tell_scene"]
