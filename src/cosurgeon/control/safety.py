"""The safety bound of every tool command: :func:`~cosurgeon.task.safety.bound_command` and its
:class:`~cosurgeon.task.safety.SafetyLimits`.

The function lives in :mod:`cosurgeon.task.safety`, below the environment, so that the environment's loop-rate step
(``PegTransferEnv(decision_ticks=...)``, what the agents are trained in) bounds each tick with the same code as the
shared-control loop. This module keeps the control layer's name for it.
"""

from cosurgeon.task.safety import SafeCommand, SafetyLimits, bound_command

__all__ = ["SafeCommand", "SafetyLimits", "bound_command"]
