"""TorchRL transforms that put the task automaton into an environment.

:class:`AutomatonTransform` tracks the DFA state ω (and optionally the product reward of paper
Eq. 4); :class:`LabelingTransform` turns any env's observations into the symbols it reads;
:class:`PotentialAdvice` adds a teacher's potential-based advice to the reward.
"""

from torchrl_automaton.transforms.advice import PotentialAdvice
from torchrl_automaton.transforms.automaton import AutomatonTransform, potential
from torchrl_automaton.transforms.labeling import LabelingTransform

__all__ = ["AutomatonTransform", "LabelingTransform", "PotentialAdvice", "potential"]
