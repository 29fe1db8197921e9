"""TorchRL transforms that put the task automaton into an environment.

:class:`AutomatonTransform` tracks the DFA state ω (and ends episodes on accept/dead);
:class:`ProductReward` replaces the reward by the product reward of paper Eq. 4;
:class:`LabelingTransform` turns any env's observations into the symbols it reads;
:class:`PotentialAdvice` adds a teacher's potential-based advice to the reward;
:class:`SeedBlock` tells which seed of a seed batch each env row belongs to;
:class:`EnvTermination` keeps the env's own termination apart from the automaton's.
"""

from torchrl_automaton.transforms.advice import PotentialAdvice
from torchrl_automaton.transforms.automaton import AutomatonTransform
from torchrl_automaton.transforms.env_termination import EnvTermination
from torchrl_automaton.transforms.labeling import LabelingTransform
from torchrl_automaton.transforms.product_reward import ProductReward, potential
from torchrl_automaton.transforms.seed_block import SeedBlock

__all__ = ["AutomatonTransform", "EnvTermination", "LabelingTransform", "PotentialAdvice", "ProductReward", "SeedBlock",
           "potential"]
