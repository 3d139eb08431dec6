"""GAIL, Random GAIL and tGAIL on Stable-Baselines3 PPO, built from free functions.

The generator is SB3's PPO, unmodified. The adversarial part lives around it:

- :class:`Discriminator` ``D(s, a)``: an MLP giving the logit of "this pair comes from the expert";
- :func:`update_discriminator`: binary cross-entropy steps, expert pairs labelled 1 and generator pairs 0;
- :class:`DiscriminatorReward`: a ``VecEnvWrapper`` that replaces the env reward with ``-log(1 - D(s, a))``;
- :class:`StartStates` and the selectors :class:`DemoStarts` (GAIL), :class:`UniformStarts` (Random GAIL) and
  :class:`TransverseStarts` (tGAIL): where each training episode starts; :data:`SELECTORS` maps each variant to
  its selector's factory;
- :func:`train_gail`: the loop, from free functions. :func:`collect_rollout` is one PPO rollout-and-update
  (``PPO.learn`` over one rollout, from fresh episodes), :func:`discriminator_step` the discriminator updates on that
  rollout, then the start selector learns the episode outcomes; :func:`write_checkpoint` writes the training
  checkpoint, tagged :data:`CHECKPOINT_FORMAT` (:func:`check_checkpoint_format` refuses another format).

One concern per module, bottom to top:

- :mod:`cosurgeon.agents.gail.config`: :class:`GAILConfig` and its ``--set KEY=VALUE`` parsing, :data:`VARIANTS`;
- :mod:`cosurgeon.agents.gail.normalizer`: :class:`ObsNormalizer`, the input map of the policy and ``D``;
- :mod:`cosurgeon.agents.gail.starts`: the start selectors, :data:`SELECTORS` and :func:`make_selector`;
- :mod:`cosurgeon.agents.gail.rollout`: the generator (PPO setup, :class:`Rollout`, :func:`collect_rollout`, the
  learning-rate and exploration schedules, behaviour cloning);
- :mod:`cosurgeon.agents.gail.discriminator`: :class:`Discriminator`, its updates and the reward wrapper;
- :mod:`cosurgeon.agents.gail.checkpoint`: :class:`GAILPolicy`, the checkpoint format, :class:`TrainingState`;
- :mod:`cosurgeon.agents.gail.train`: :func:`train_gail` and :func:`train_gail_job`.

Every name is importable from :mod:`cosurgeon.agents.gail` itself.

The loop uses only SB3's public API; where SB3 has no public way (starting a rollout from fresh episodes, setting
the learning rate of a model in training), :func:`collect_rollout` and :func:`set_learning_rate` say how they do it,
and pyproject.toml pins the SB3 versions that this was tested with.

**Absorbing states.** ``-log(1 - D)`` is positive, so a generator would rather never finish: success terminates
the episode and ends the reward. Following Kostrikov et al. (2019, "Discriminator-Actor-Critic"), the discriminator
also sees an absorbing pair ``(s_abs, 0)``, which is a zero observation with an extra flag of 1. The expert's
demonstrations end in it, and so do the generator's successful episodes. A terminating step earns
``gamma / (1 - gamma) * r(s_abs)`` on top, which is the discounted value of staying absorbed for ever. Truncated
episodes bootstrap as usual.

**Inputs and regularisation** (the same for all variants): the policy and ``D`` see the task-frame features of
:mod:`cosurgeon.agents.features`; ``D`` has a zero-centred gradient penalty; behaviour cloning initialises the policy
and a few BC steps follow each PPO update; the PPO learning rate decays linearly; the kept agent (``actor.npz``) is
the evaluated policy with the best random-start success.

**tGAIL (Algorithm 1 of the paper).** There are candidate start points ``phi``. They are states along the expert
trajectories (every ``traj_stride``-th step; approach states with the block on its peg and transfer states with it
held) plus a coarse grid of tool poses over the start box: x, y, z points times tool yaws. Each candidate ``j`` keeps a
running failure-rate estimate ``f_j``, an exponential moving average of the outcomes of the episodes that started
there: ``f_j <- (1 - beta) f_j + beta * failed``. An episode counts as failed when it ends without success. Untried
candidates have ``f_j = 1``. Candidates are ranked worst first: highest ``f_j``, then least tried, then lowest index.
Each iteration the GAIL update ``min_G max_D V(D, G)`` is made on episodes that start from the worst points:

- ``rule="argmax"`` (the paper's rule, literally): every episode of the iteration starts from ``phi_i = argmax_j f_j``;
- ``rule="argmax-batch"`` (the default): each of the ``n_envs`` parallel environments starts from one of the
  ``n_envs`` worst candidates (``argmax`` over a vectorised rollout; with one environment it is ``argmax``);
- ``rule="prioritised"``: each episode draws its start with probability proportional to ``f_j + 0.05``.
"""

from cosurgeon.agents.gail.checkpoint import (
    CHECKPOINT_FORMAT,
    GAILPolicy,
    TrainingState,
    check_checkpoint_format,
    read_training_state,
    write_checkpoint,
)
from cosurgeon.agents.gail.config import REWARD_FORMS, TGAIL_RULES, VARIANTS, GAILConfig
from cosurgeon.agents.gail.discriminator import (
    Discriminator,
    discriminator_step,
    expert_inputs,
    update_discriminator,
)
from cosurgeon.agents.gail.discriminator import _vec_reward_wrapper as _vec_reward_wrapper
from cosurgeon.agents.gail.normalizer import NormalizeObs, ObsNormalizer
from cosurgeon.agents.gail.rollout import (
    BehaviourCloning,
    Rollout,
    behaviour_cloning,
    collect_rollout,
    exploration_log_std,
    learning_rate,
    make_ppo,
    make_vec_env,
    set_exploration,
    set_learning_rate,
)
from cosurgeon.agents.gail.starts import (
    SELECTORS,
    DemoStarts,
    SelectorContext,
    StartStates,
    StartStateWrapper,
    TransverseStarts,
    UniformStarts,
    make_selector,
    tgail_obstacle_poses,
)
from cosurgeon.agents.gail.train import _eval_seeds as _eval_seeds
from cosurgeon.agents.gail.train import evaluate_policy, train_gail, train_gail_job

__all__ = [
    "CHECKPOINT_FORMAT",
    "REWARD_FORMS",
    "SELECTORS",
    "TGAIL_RULES",
    "VARIANTS",
    "BehaviourCloning",
    "DemoStarts",
    "Discriminator",
    "GAILConfig",
    "GAILPolicy",
    "NormalizeObs",
    "ObsNormalizer",
    "Rollout",
    "SelectorContext",
    "StartStateWrapper",
    "StartStates",
    "TrainingState",
    "TransverseStarts",
    "UniformStarts",
    "behaviour_cloning",
    "check_checkpoint_format",
    "collect_rollout",
    "discriminator_step",
    "evaluate_policy",
    "expert_inputs",
    "exploration_log_std",
    "learning_rate",
    "make_ppo",
    "make_selector",
    "make_vec_env",
    "read_training_state",
    "set_exploration",
    "set_learning_rate",
    "tgail_obstacle_poses",
    "train_gail",
    "train_gail_job",
    "update_discriminator",
    "write_checkpoint",
]
