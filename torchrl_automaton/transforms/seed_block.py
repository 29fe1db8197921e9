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

    Args:
        num_blocks: K, the number of seeds; the env's batch size must be ``[K·N]``.
        key: the entry written (default ``"seed_block"``).

    Example:
        >>> from torchrl.envs import TransformedEnv
        >>> from torchrl_automaton.envs import make_env
        >>> env = TransformedEnv(make_env("dungeon_quest", batch_size=[6]), SeedBlock(3))
        >>> env.reset()["seed_block"].tolist()
        [0, 0, 1, 1, 2, 2]
        >>> env.observation_spec["seed_block"].space.n
        3
    """

    def __init__(self, num_blocks: int, key: NestedKey = "seed_block") -> None:
        if isinstance(num_blocks, bool) or not isinstance(num_blocks, int) or num_blocks < 1:
            raise ValueError(f"num_blocks must be a positive int, got {num_blocks!r}")
        super().__init__(in_keys=[], out_keys=[key])
        self.num_blocks = num_blocks
        self.key = key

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
        return observation_spec

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        tensordict_reset.set(self.key, self._blocks(tensordict_reset.batch_size, tensordict_reset.device))
        return tensordict_reset

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        next_tensordict.set(self.key, self._blocks(next_tensordict.batch_size, next_tensordict.device))
        return next_tensordict
