"""Automaton distillation: the teacher's automaton-level Q table and the student's losses.

``AutomatonQ`` holds ``Q_avg[ω, σ]`` and the teacher's counts; ``DistillationEstimator`` blends a
TorchRL loss's TD target with it; ``DistillationDQNLoss`` / ``DistillationDDPGLoss`` /
``DistillationTD3Loss`` are TorchRL's losses with that estimator installed. The student starts
from prior knowledge: a tabular one from ``Q_avg`` (``init_table_from_automaton_q``), a DDPG/TD3
critic from the teacher's lifted table (``fit_critic_prior``) and its actor greedy on that
critic (``fit_actor_prior``) or regressed onto the teacher's greedy moves
(``clone_teacher_policy``), a DQN network from the same table (``fit_q_prior``). The lifted
start puts the teacher's table through φ_s into a tabular student (``lift_teacher_table``).
The planned teacher solves surrogate ⊗ DFA by ``value_iteration``. ``LargeMarginDQNLoss``
is DQfD's (Hester et al. 2018), for the offline-to-online baseline. See ``docs/distillation.md``.
"""

from torchrl_automaton.objectives.automaton_q import AutomatonQ
from torchrl_automaton.objectives.critic_prior import (
    clone_teacher_policy,
    fit_actor_prior,
    fit_critic_prior,
    fit_q_prior,
    q_prior_agreement,
    teacher_state_values,
)
from torchrl_automaton.objectives.distillation import (
    DistillationDDPGLoss,
    DistillationDQNLoss,
    DistillationEstimator,
    DistillationTD3Loss,
    init_table_from_automaton_q,
)
from torchrl_automaton.objectives.large_margin import LargeMarginDQNLoss
from torchrl_automaton.objectives.lift import lift_teacher_table
from torchrl_automaton.objectives.value_iteration import planned_experience, value_iteration

__all__ = [
    "AutomatonQ",
    "DistillationDDPGLoss",
    "DistillationDQNLoss",
    "DistillationEstimator",
    "DistillationTD3Loss",
    "LargeMarginDQNLoss",
    "clone_teacher_policy",
    "fit_actor_prior",
    "fit_critic_prior",
    "fit_q_prior",
    "init_table_from_automaton_q",
    "lift_teacher_table",
    "planned_experience",
    "q_prior_agreement",
    "teacher_state_values",
    "value_iteration",
]
