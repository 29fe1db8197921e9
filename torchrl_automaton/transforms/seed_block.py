"""Which seed of a seed batch each env row belongs to, as an observation entry.

A seed batch (:func:`~torchrl_automaton.trainers.train_seeds`) runs K seeds of one
configuration on one env of ``K·N`` rows: rows ``k·N … k·N + N − 1`` are seed k's. The agent
reads the block index like any other discrete input, so a tabular agent over
``(seed_block, position, ω)`` is K independent tables ``[K, S, Ω, A]`` in one tensor.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import Categorical, Composite
from torchrl.envs.transforms import Transform

__all__ = ["SeedBlock"]


class SeedBlock(Transform):
    """Write the constant long entry ``seed_block`` ``[K·N]``: ``k`` on rows ``k·N … k·N + N − 1``.

    With ``automaton_states`` (|Ω|, for a transform after the
    :class:`~torchrl_automaton.transforms.AutomatonTransform`) it also writes each row's
    automaton state numbered per seed, ``seed_automaton_state = k·|Ω| + ω``: the index into K
    stacked automaton-level tables (the paper's distillation, ``Q_avg`` and η per seed).

    Args:
        num_blocks: K, the number of seeds; the env's batch size must be ``[K·N]``.
        key: the entry written (default ``"seed_block"``).
        automaton_states: |Ω|, or ``None`` (no per-seed automaton state).
        automaton_state_key, seed_automaton_state_key: the ω read and the entry written.

    Example:
        >>> from torchrl.envs import TransformedEnv
        >>> from torchrl_automaton.envs import make_env
        >>> env = TransformedEnv(make_env("dungeon_quest", batch_size=[6]), SeedBlock(3))
        >>> env.reset()["seed_block"].tolist()
        [0, 0, 1, 1, 2, 2]
        >>> env.observation_spec["seed_block"].space.n
        3
    """

    def __init__(self, num_blocks: int, key: NestedKey = "seed_block", *, automaton_states: int | None = None,
                 automaton_state_key: NestedKey = "automaton_state",
                 seed_automaton_state_key: NestedKey = "seed_automaton_state") -> None:
        checked = {"num_blocks": num_blocks}
        if automaton_states is not None:
            checked["automaton_states"] = automaton_states
        for name, value in checked.items():
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be a positive int, got {value!r}")
        offsets = automaton_states is not None
        super().__init__(in_keys=[automaton_state_key] if offsets else [],
                         out_keys=[key, seed_automaton_state_key] if offsets else [key])
        self.num_blocks = num_blocks
        self.key = key
        self.automaton_states = automaton_states
        self.automaton_state_key = automaton_state_key
        self.seed_automaton_state_key = seed_automaton_state_key

    def _blocks(self, batch_size: torch.Size, device) -> torch.Tensor:
        if len(batch_size) != 1 or batch_size[0] % self.num_blocks:
            raise ValueError(f"SeedBlock({self.num_blocks}) needs an env with batch size [K·N] = "
                             f"[{self.num_blocks}·N], got {list(batch_size)}")
        rows = batch_size[0] // self.num_blocks
        return torch.arange(self.num_blocks, device=device).repeat_interleave(rows)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        self._blocks(observation_spec.shape, observation_spec.device)
        observation_spec[self.key] = Categorical(self.num_blocks, shape=observation_spec.shape, dtype=torch.long,
                                                 device=observation_spec.device)
        if self.automaton_states is not None:
            if self.automaton_state_key not in observation_spec.keys(True, True):
                raise ValueError(f"SeedBlock(automaton_states=...) reads {self.automaton_state_key!r}: put it after "
                                 "the AutomatonTransform")
            observation_spec[self.seed_automaton_state_key] = Categorical(
                self.num_blocks * self.automaton_states, shape=observation_spec.shape, dtype=torch.long,
                device=observation_spec.device)
        return observation_spec

    def _write(self, td: TensorDictBase) -> TensorDictBase:
        blocks = self._blocks(td.batch_size, td.device)
        td.set(self.key, blocks)
        if self.automaton_states is not None:
            td.set(self.seed_automaton_state_key, blocks * self.automaton_states + td.get(self.automaton_state_key))
        return td

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._write(tensordict_reset)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._write(next_tensordict)
