"""The algorithms, one module each: its config node, agent builder, distillation loss and start
from the teacher, registered with :func:`~torchrl_automaton.trainers.register_algorithm`.
Every module of this package is imported with it, so a new algorithm is one module here and
one ``conf/algo/<name>.yaml``."""

import pkgutil
from importlib import import_module

BUILTIN = ("qlearning", "dqn", "ddpg", "td3")  # the registry's order
for _name in (*BUILTIN, *sorted(m.name for m in pkgutil.iter_modules(__path__) if m.name not in BUILTIN)):
    import_module(f"{__name__}.{_name}")

from torchrl_automaton.trainers.algorithms.ddpg import DDPGConfig  # noqa: E402
from torchrl_automaton.trainers.algorithms.dqn import DQNConfig  # noqa: E402
from torchrl_automaton.trainers.algorithms.qlearning import QLearningConfig  # noqa: E402
from torchrl_automaton.trainers.algorithms.td3 import TD3Config  # noqa: E402

__all__ = ["BUILTIN", "DDPGConfig", "DQNConfig", "QLearningConfig", "TD3Config"]
