"""EG MaxEnt IRL: epsilon-greedy Q-learning over a reward learned by maximum-entropy inverse RL, on a q-table.

This is the tabular learner of the paper's first study (its ref. [12]; paper sections II-A and IV-A): the observation
is discretised, a reward is recovered from demonstrations with maximum-entropy IRL (Ziebart, Maas, Bagnell and Dey,
"Maximum Entropy Inverse Reinforcement Learning", AAAI 2008), and a q-table is trained on that reward with
epsilon-greedy Q-learning. The paper reports that it generalises worst of its agents (117 of 1000 random starts, where
GAIL reaches 452): a q-table only knows the cells it was trained on.

One concept per module, bottom to top:

- :mod:`cosurgeon.agents.maxent.mdp`: the finite-MDP maths, pure functions on a transition model and a feature
  matrix (soft value iteration, state visitation frequencies, feature expectations, the demonstrations'
  log-likelihood and its gradient, gradient-ascent MaxEnt IRL);
- :mod:`cosurgeon.agents.maxent.qlearning`: epsilon-greedy tabular Q-learning on the learned reward;
- :mod:`cosurgeon.envs.grid`: the peg-transfer discretisation (an env concern): a grid over the workspace times the
  task stage (:class:`~cosurgeon.envs.grid.GridSpec`, :class:`~cosurgeon.envs.grid.PegTransferMDP`);
- :mod:`cosurgeon.agents.maxent.config`: :class:`MaxEntIRLConfig`;
- :mod:`cosurgeon.agents.maxent.poses`: the :class:`KeyPoses` (grasp and release) read off the demonstrations;
- :mod:`cosurgeon.agents.maxent.checkpoint`: the checkpoint (plain JSON and ``.npz``, format
  :data:`CHECKPOINT_FORMAT`), written from and read into the fields of a q-table agent;
- :mod:`cosurgeon.agents.maxent.policy`: :class:`MaxEntIRLPolicy`, which executes the q-table in the continuous
  environment, and :func:`load_checkpoint`;
- :mod:`cosurgeon.agents.maxent.train`: :func:`train_maxent_irl` and :func:`train_and_evaluate_maxent_irl`.

Where the agent generalises depends mostly on where Q-learning starts (``MaxEntIRLConfig.q_starts``): from the
demonstrations' start (the default, as plain GAIL trains; the paper's setting) the q-table is only right near their
path; with exploring starts over every cell (as Random GAIL draws random starts) it is right almost everywhere, because
in this task only the tool pose varies between starts while the block and the goal peg stay where the demonstrations
had them.
"""

from cosurgeon.agents.maxent.checkpoint import CHECKPOINT_FORMAT, save_checkpoint
from cosurgeon.agents.maxent.config import MaxEntIRLConfig
from cosurgeon.agents.maxent.mdp import (
    IRLStep,
    SoftPolicy,
    demo_log_likelihood,
    feature_expectations,
    maxent_backward_pass,
    maxent_gradient,
    maxent_irl,
    pad_states,
    state_visitation_frequencies,
)
from cosurgeon.agents.maxent.policy import KeyPoses, MaxEntIRLPolicy, load_checkpoint
from cosurgeon.agents.maxent.qlearning import epsilon_greedy_q_learning
from cosurgeon.agents.maxent.train import MaxEntIRLRun, key_poses, train_and_evaluate_maxent_irl, train_maxent_irl
from cosurgeon.envs.grid import ACTIONS, GridSpec, PegTransferMDP

__all__ = [
    "ACTIONS",
    "CHECKPOINT_FORMAT",
    "GridSpec",
    "IRLStep",
    "KeyPoses",
    "MaxEntIRLConfig",
    "MaxEntIRLPolicy",
    "MaxEntIRLRun",
    "PegTransferMDP",
    "SoftPolicy",
    "demo_log_likelihood",
    "epsilon_greedy_q_learning",
    "feature_expectations",
    "key_poses",
    "load_checkpoint",
    "maxent_backward_pass",
    "maxent_gradient",
    "maxent_irl",
    "pad_states",
    "save_checkpoint",
    "state_visitation_frequencies",
    "train_and_evaluate_maxent_irl",
    "train_maxent_irl",
]
