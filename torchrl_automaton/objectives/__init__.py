"""Automaton distillation: the teacher's automaton-level Q table and the student's losses.

``AutomatonQ`` holds ``Q_avg[ω, σ]`` and the teacher's counts; ``DistillationEstimator`` blends a
TorchRL loss's TD target with it; ``DistillationDQNLoss`` / ``DistillationDDPGLoss`` /
``DistillationTD3Loss`` are TorchRL's losses with that estimator installed. See
``docs/distillation.md``.
"""

from torchrl_automaton.objectives.automaton_q import AutomatonQ
from torchrl_automaton.objectives.distillation import (
    DistillationDDPGLoss,
    DistillationDQNLoss,
    DistillationEstimator,
    DistillationTD3Loss,
    init_table_from_automaton_q,
)

__all__ = [
    "AutomatonQ",
    "DistillationDDPGLoss",
    "DistillationDQNLoss",
    "DistillationEstimator",
    "DistillationTD3Loss",
    "init_table_from_automaton_q",
]
