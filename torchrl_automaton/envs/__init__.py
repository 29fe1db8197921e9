"""Benchmark environments of the paper (§5, Appendix A) as batched TorchRL envs, and the registry.

``make_env(name, role, batch_size, ...)`` builds one of :data:`ENV_NAMES` or an env that
:func:`register_env` added; :func:`gym_labelled_env` turns a gymnasium env into one. Importing
this package also registers every domain with gymnasium as ``torchrl_automaton/<Name>[Teacher]-v0``.
See ``docs/envs.md`` for the env protocol, the maps, conventions and benchmark numbers.

Example:
    >>> from torchrl_automaton.envs import ENV_NAMES, make_env
    >>> env = make_env("officeworld", batch_size=[16], seed=0)
    >>> env.rollout(5, break_when_any_done=False)["next", "label"].shape
    torch.Size([16, 5])
"""

from torchrl_automaton.envs.continuous import ContinuousEnv
from torchrl_automaton.envs.grid import ACTIONS, GridEnv, GridLayout
from torchrl_automaton.envs.gym import AutomatonGymEnv, LabelledGymEnv, gym_id, gym_labelled_env, register_gym_envs
from torchrl_automaton.envs.registry import ENV_NAMES, GYM_NAMES, load_factory, make_env, register_env, registered_envs
from torchrl_automaton.envs.task import Outcome, TaskTable
from torchrl_automaton.labelled_env import LabelledEnv, LabelledEnvBase, check_env_protocol

GYM_IDS: tuple[str, ...] = tuple(register_gym_envs())

__all__ = [
    "ACTIONS",
    "AutomatonGymEnv",
    "ContinuousEnv",
    "ENV_NAMES",
    "GYM_IDS",
    "GYM_NAMES",
    "GridEnv",
    "GridLayout",
    "LabelledEnv",
    "LabelledEnvBase",
    "LabelledGymEnv",
    "Outcome",
    "TaskTable",
    "check_env_protocol",
    "gym_id",
    "gym_labelled_env",
    "load_factory",
    "make_env",
    "register_env",
    "register_gym_envs",
    "registered_envs",
]
