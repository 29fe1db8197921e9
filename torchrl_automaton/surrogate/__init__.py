"""The learned surrogate teacher (paper §4.2): abstractions, transition counts, ``SurrogateEnv``.

``D ──φ_s, φ_a──▶ TransitionModel (counts N[s,a,s'], label counts, Laplace α) ──▶ SurrogateEnv``.
:func:`torchrl_automaton.pipeline.build_surrogate` does the whole chain for a registered env from
one ``source`` value (it collects data, so it lives in the pipeline layer). See ``docs/surrogate.md``.

Example:
    >>> from torchrl.envs.utils import check_env_specs
    >>> from torchrl_automaton.pipeline import build_surrogate
    >>> env = build_surrogate("dungeon_quest", num_episodes=100, batch_size=[16], seed=0)
    >>> check_env_specs(env)
    >>> env.rollout(10, break_when_any_done=False)["next", "label"].shape
    torch.Size([16, 10])
"""

from torchrl_automaton.surrogate.abstraction import (
    Abstraction,
    GridCoarsening,
    GridDiscretization,
    Identity,
    PrototypeActions,
    abstraction_from_dict,
)
from torchrl_automaton.surrogate.env import SurrogateEnv, cumulative_table
from torchrl_automaton.surrogate.fidelity import KernelFidelity, kernel_fidelity, true_abstract_kernel
from torchrl_automaton.surrogate.success import start_success, success_probability
from torchrl_automaton.surrogate.transition_model import SUPPORTS, TransitionModel

__all__ = [
    "SUPPORTS",
    "Abstraction",
    "GridCoarsening",
    "GridDiscretization",
    "Identity",
    "KernelFidelity",
    "PrototypeActions",
    "SurrogateEnv",
    "TransitionModel",
    "abstraction_from_dict",
    "cumulative_table",
    "kernel_fidelity",
    "start_success",
    "success_probability",
    "true_abstract_kernel",
]
