"""One trial: the loop that joins a robot, the shared controller, an operator and an agent, and what it leaves.

- :mod:`cosurgeon.trial.loop`: :func:`run_trial` (a simulated trial, built here) and :func:`run_shared_trial` (the
  loop over given pieces);
- :mod:`cosurgeon.trial.log`: :class:`TrialLog` and :class:`TrialResult`;
- :mod:`cosurgeon.trial.planner`: the agent's reference path for the deviation distance D;
- :mod:`cosurgeon.trial.deployed`: an agent alone in this loop;
- :mod:`cosurgeon.trial.teleop`: the loop behind the MuJoCo viewer, for a person at a device;
- :mod:`cosurgeon.trial.demos`: trials written as a demonstration set.

The per-tick maths the loop calls (arbitration, modes, tremor, safety, deviation) is :mod:`cosurgeon.control`, which
needs no simulator; the trial's metrics are :mod:`cosurgeon.study.metrics`.
"""

from cosurgeon.trial.log import TRIAL_STATUSES, TrialLog, TrialResult, TrialStatus
from cosurgeon.trial.loop import run_shared_trial, run_trial, scene_obstacle_pose

__all__ = [
    "TRIAL_STATUSES",
    "TrialLog",
    "TrialResult",
    "TrialStatus",
    "run_shared_trial",
    "run_trial",
    "scene_obstacle_pose",
]
