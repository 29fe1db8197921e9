"""The env's own termination, kept apart from an automaton's.

An :class:`~torchrl_automaton.transforms.AutomatonTransform` ORs the DFA's verdict (an accepting
or dead state) into ``terminated``: afterwards nothing says whether the env ended the episode
or the DFA did. Put before it, :class:`EnvTermination` copies the env's flag into an
observation entry, so that a learner of the DFA (``pipeline.rounds``) can label an episode the
DFA cut short by what the env said of it: the env went on after that prefix.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import Categorical, Composite
from torchrl.envs.transforms import Transform

__all__ = ["EnvTermination"]


class EnvTermination(Transform):
    """Copy the env's ``terminated`` flag into ``env_terminated`` (``False`` at reset).

    Args:
        terminated_key: the env's flag (default ``"terminated"``).
        out_key: the observation entry written (default ``"env_terminated"``).

    Example:
        >>> import torch
        >>> from torchrl.envs import Compose, TransformedEnv
        >>> from torchrl_automaton.automata import DFA
        >>> from torchrl_automaton.envs import make_env
        >>> from torchrl_automaton.transforms import AutomatonTransform
        >>> base = make_env("dungeon_quest", batch_size=[1])
        >>> key_ends_it = DFA.from_transitions(2, base.alphabet, {(0, 1): 1}, accepting=[1])
        >>> env = TransformedEnv(base, Compose(EnvTermination(), AutomatonTransform(key_ends_it)))
        >>> env.reset()["env_terminated"].tolist()
        [[False]]
    """

    def __init__(self, terminated_key: NestedKey = "terminated", out_key: NestedKey = "env_terminated") -> None:
        super().__init__(in_keys=[terminated_key], out_keys=[out_key])
        self.terminated_key, self.out_key = terminated_key, out_key

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        flag = next_tensordict.get(self.terminated_key, None)
        if flag is None:
            raise ValueError(f"EnvTermination reads the env's {self.terminated_key!r} flag; the step output has none")
        next_tensordict.set(self.out_key, flag.clone())
        return next_tensordict

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        shape = self.parent.full_done_spec[self.terminated_key].shape
        tensordict_reset.set(self.out_key, torch.zeros(shape, dtype=torch.bool, device=tensordict_reset.device))
        return tensordict_reset

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        flag = self.parent.full_done_spec[self.terminated_key]
        observation_spec[self.out_key] = Categorical(2, shape=flag.shape, dtype=torch.bool, device=flag.device)
        return observation_spec
