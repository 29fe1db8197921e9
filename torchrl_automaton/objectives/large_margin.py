"""DQfD's large-margin loss on demonstrated actions, beside TorchRL's DQN loss.

Deep Q-learning from Demonstrations (Hester et al. 2018, "Deep Q-learning from Demonstrations",
AAAI) adds to the TD loss, on transitions from demonstrations only, the supervised term::

    J_E(Q) = max_a [Q(s, a) + l(a_E, a)] − Q(s, a_E),     l(a_E, a) = margin if a ≠ a_E else 0

which is zero exactly when the demonstrated action ``a_E`` is greedy by at least ``margin``. It
grounds the values of the actions the data never took, which TD on the data alone leaves free.
This module is that term; which rows are demonstrations is the batch's own flag
(``tensor_keys.demonstration``, ``"offline"`` by default: the training loop flags the rows it
drew from the offline dataset, :func:`~torchrl_automaton.trainers.train`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torchrl.objectives import DQNLoss

__all__ = ["LargeMarginDQNLoss"]


class LargeMarginDQNLoss(DQNLoss):
    """TorchRL's ``DQNLoss`` plus DQfD's large-margin term on the demonstration rows of a batch.

    Args:
        value_network: as ``DQNLoss``'s (its other arguments too, by keyword).

    Keyword Args:
        margin: ``l`` for every non-demonstrated action (DQfD: 0.8); > 0.
        margin_weight: λ, the term's weight (DQfD: 1.0); ≥ 0. It is returned apart, as
            ``"loss_margin"``, already weighted; a rowless batch (no demonstration in it) gives 0.

    The demonstration flag is a bool entry ``[*batch]`` (or ``[*batch, 1]``) under
    ``tensor_keys.demonstration``; a batch without it is refused.

    Example:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from tensordict.nn import TensorDictModule, TensorDictSequential
        >>> from torchrl.data import OneHot
        >>> from torchrl.modules import QValueModule
        >>> net = TensorDictModule(torch.nn.Linear(2, 3), ["observation"], ["action_value"])
        >>> spec = OneHot(3)
        >>> loss = LargeMarginDQNLoss(TensorDictSequential(net, QValueModule(spec=spec)), action_space=spec,
        ...                           margin=0.8, delay_value=False)
        >>> batch = TensorDict({"observation": torch.ones(4, 2), "action": torch.eye(3)[[0, 1, 2, 0]],
        ...                     "offline": torch.tensor([True, True, False, False]),
        ...                     "next": {"observation": torch.ones(4, 2), "reward": torch.zeros(4, 1),
        ...                              "done": torch.ones(4, 1, dtype=torch.bool),
        ...                              "terminated": torch.ones(4, 1, dtype=torch.bool)}}, [4])
        >>> sorted(loss(batch).keys())
        ['loss', 'loss_margin']
    """

    @dataclass
    class _AcceptedKeys(DQNLoss._AcceptedKeys):
        """``DQNLoss``'s keys and ``demonstration``: the bool flag of a batch's demonstration rows
        (default ``"offline"``)."""

        demonstration: NestedKey = "offline"

    default_keys = _AcceptedKeys

    def __init__(self, value_network, *, margin: float = 0.8, margin_weight: float = 1.0, **kwargs) -> None:
        for name, value, positive in (("margin", margin, True), ("margin_weight", margin_weight, False)):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError(f"{name} must be a real number, got {type(value).__name__}")
            if not math.isfinite(value) or value < 0 or (positive and value == 0):
                raise ValueError(f"{name} must be finite and {'> 0' if positive else '>= 0'}, got {value}")
        super().__init__(value_network, **kwargs)
        self.margin, self.margin_weight = float(margin), float(margin_weight)

    def forward(self, tensordict: TensorDictBase) -> TensorDict:
        out = super().forward(tensordict)
        key = self.tensor_keys.demonstration
        flag = tensordict.get(key, None)
        if flag is None:
            raise KeyError(f"LargeMarginDQNLoss reads the demonstration flag {key!r} (bool per row); the batch has "
                           "none (set_keys(demonstration=...) names another entry)")
        flag = flag.reshape(tensordict.batch_size)
        if flag.dtype != torch.bool:
            raise TypeError(f"the demonstration flag {key!r} must be bool, got {flag.dtype}")
        if not flag.any():
            out.set("loss_margin", torch.zeros((), device=out["loss"].device))
            return out
        demos = tensordict[flag]
        expert = demos.get(self.tensor_keys.action)  # read first: the value network writes its greedy action
        demos = demos.select(*self.value_network.in_keys).clone(False)
        with self.value_network_params.to_module(self.value_network, preserve_module_state=False):
            self.value_network(demos)
        values = demos.get(self.tensor_keys.action_value)
        if expert.shape != values.shape:  # a categorical action: its index
            expert = torch.nn.functional.one_hot(expert.long().reshape(values.shape[:-1]), values.shape[-1])
        expert = expert.to(values.dtype)
        large_margin = (values + self.margin * (1.0 - expert)).max(-1).values - (values * expert).sum(-1)
        out.set("loss_margin", self.margin_weight * large_margin.mean())
        return out
