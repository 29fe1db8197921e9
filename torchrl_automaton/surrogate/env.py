"""``SurrogateEnv``: a batched TorchRL env that samples from a :class:`TransitionModel`.

A step draws ``s' ~ T̂(s, a, ·)`` and then ``σ ~ P̂(σ | s, a, s')`` by inverse CDF: the model is
precomputed into cumulative tables ``[S·A, S]`` and ``[S·A·S, Σ]``, a step gathers one row of
each per env and counts how many entries lie at or below a uniform draw, so a step costs a
few tensor ops whatever the batch size. The env never terminates by itself: accept/dead
termination comes from :class:`~torchrl_automaton.transforms.AutomatonTransform`, and the
episode is truncated at ``time_limit`` (a step counter in the state).
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import TensorDictBase
from torchrl.data import Bounded, Categorical

from torchrl_automaton.labelled_env import LabelledEnvBase, check_time_limit
from torchrl_automaton.surrogate.transition_model import TransitionModel

__all__ = ["SurrogateEnv", "cumulative_table"]


def cumulative_table(probabilities: torch.Tensor) -> torch.Tensor:
    """Float32 CDF rows of float ``[..., K]`` distributions, for inverse-CDF sampling.

    A row is normalised in float64 before the cast and its entries from the last one with
    mass onwards are exactly 1.0, so ``(cdf <= u).sum(-1)`` with ``u ∈ [0, 1)`` is always an
    index that has positive probability (rounding can neither overflow past ``K − 1`` nor
    land on a zero-mass entry at the end).

    Example:
        >>> import torch
        >>> from torchrl_automaton.surrogate import cumulative_table
        >>> cdf = cumulative_table(torch.tensor([[0.5, 0.0, 0.5, 0.0]]))
        >>> cdf.tolist(), int((cdf <= 0.7).sum())
        ([[0.5, 0.5, 1.0, 1.0]], 2)
    """
    p = probabilities.double()
    cdf = torch.cumsum(p, -1)
    cdf = cdf / cdf[..., -1:]
    # 1.0 from the last entry with mass on: zero-mass tails can never be drawn
    last = (p > 0).long().cumsum(-1) == (p > 0).long().sum(-1, keepdim=True)
    return torch.where(last, 1.0, cdf).float()


def _observation_table(num_states: int, grid_shape: tuple[int, int] | None) -> torch.Tensor:
    # the grid envs' features: one-hot(row) ⊕ one-hot(col), so a teacher network sized for
    # the teacher map takes surrogate observations unchanged
    if grid_shape is None:
        return torch.eye(num_states)
    H, W = grid_shape
    cells = torch.arange(num_states)
    return torch.cat([torch.nn.functional.one_hot(cells // W, H), torch.nn.functional.one_hot(cells % W, W)],
                     -1).float()


class SurrogateEnv(LabelledEnvBase):
    """The learned surrogate teacher MDP (paper §4.2), batched and vectorised.

    Keys (as in the grid envs): ``position`` long ``[*B]`` (abstract state), ``observation``
    float ``[*B, H+W]`` (one-hot row ⊕ one-hot column when the model has a ``grid_shape``,
    else one-hot ``[*B, S]``), ``label`` long ``[*B]``, ``elapsed_steps`` long ``[*B]``
    (state), ``reward`` float ``[*B, 1]`` (always 0: the task reward comes from a
    :class:`~torchrl_automaton.transforms.ProductReward`), ``done``/``terminated``/``truncated`` bool
    ``[*B, 1]`` (``terminated`` is always ``False``). Action: ``Categorical(A)`` index ``[*B]``.
    Resets draw the start state from the data's start distribution (the reset emits label 0).

    Args:
        model: the transition model.

    Keyword Args:
        time_limit: steps after which an episode is truncated.
        batch_size: number of parallel envs.
        device: where the tables and TensorDicts live.
        seed: seeds the env's own ``torch.Generator`` (all sampling uses it).
        name: a label for error messages.

    Example:
        >>> from torchrl.envs import TransformedEnv
        >>> from torchrl.envs.utils import check_env_specs
        >>> from torchrl_automaton.data import collect_dataset
        >>> from torchrl_automaton.surrogate import GridCoarsening, SurrogateEnv, TransitionModel
        >>> from torchrl.envs import Compose
        >>> from torchrl_automaton.transforms import AutomatonTransform, ProductReward
        >>> data = collect_dataset("dungeon_quest", num_episodes=100, batch_size=100, seed=0)
        >>> model = TransitionModel.from_dataset(data, GridCoarsening((10, 10), 2))
        >>> env = SurrogateEnv(model, time_limit=50, batch_size=[8], seed=0)
        >>> check_env_specs(env)
        >>> rollout = env.rollout(50, break_when_any_done=False)
        >>> rollout["next", "position"].shape, bool(rollout["next", "truncated"][:, -1].all())
        (torch.Size([8, 50]), True)
        >>> from torchrl_automaton.automata import rpni
        >>> dfa = rpni(data.traces(), alphabet_size=len(data.alphabet), alphabet=data.alphabet)
        >>> check_env_specs(TransformedEnv(env, Compose(AutomatonTransform(dfa), ProductReward(dfa, 0.99))))
    """

    def __init__(
        self,
        model: TransitionModel,
        *,
        time_limit: int,
        batch_size: int | Sequence[int] = (1,),
        device: torch.device | str = "cpu",
        seed: int | None = None,
        name: str = "surrogate",
    ) -> None:
        if not isinstance(model, TransitionModel):
            raise TypeError(f"model must be a TransitionModel, got {type(model).__name__}")
        super().__init__(device=device, batch_size=batch_size)
        self.model, self.name, self._time_limit = model, name, check_time_limit(time_limit)
        S, A, sigma = model.num_states, model.num_actions, len(model.alphabet)
        self._sizes = (S, A, sigma)
        B, dev = self.batch_size, self.device
        self._cdf = cumulative_table(model.probabilities().reshape(S * A, S)).to(dev)
        self._label_cdf = cumulative_table(model.label_probabilities().reshape(S * A * S, sigma)).to(dev)
        self._start_cdf = cumulative_table(model.start_distribution()).to(dev)
        self._obs_table = _observation_table(S, model.grid_shape).to(dev)
        self._falses = torch.zeros((*B, 1), dtype=torch.bool, device=dev)
        self._zero_reward = torch.zeros((*B, 1), dtype=torch.float32, device=dev)
        self._numel = B.numel()
        self._init_labelled(
            observation=Bounded(0.0, 1.0, shape=(*B, self._obs_table.shape[1]), dtype=torch.float32, device=dev),
            position=Categorical(S, shape=B, dtype=torch.long, device=dev),
            action=Categorical(A, shape=B, dtype=torch.long, device=dev), success=False, seed=seed)

    @property
    def alphabet(self) -> tuple[str, ...]:
        """Event names; index 0 is ``"none"``."""
        return self.model.alphabet

    @property
    def time_limit(self) -> int:
        """Steps after which an episode is truncated."""
        return self._time_limit

    @property
    def num_states(self) -> int:
        """Number of abstract states (``position`` lies in ``[0, num_states)``)."""
        return self._sizes[0]

    @property
    def num_cells(self) -> int:
        """Alias of :attr:`num_states`, as the grid envs name it."""
        return self._sizes[0]

    @property
    def grid_shape(self) -> tuple[int, int] | None:
        """``(H, W)`` of the abstract grid, or ``None``."""
        return self.model.grid_shape

    def observe(self, position: torch.Tensor) -> torch.Tensor:
        """Float ``[..., d]`` observation features of abstract states ``[...]``."""
        return self._obs_table.index_select(0, position.reshape(-1)).view(*position.shape, -1)

    # ------------------------------------------------------------------ EnvBase
    def _start(self) -> dict[str, torch.Tensor]:
        B = self.batch_size
        u = torch.rand(B, generator=self._rng, device=self.device)
        position = torch.searchsorted(self._start_cdf, u.reshape(-1), right=True).view(B)
        return {"position": position, "observation": self.observe(position)}

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        self._check_full_step(tensordict)
        S, A, _ = self._sizes
        position = tensordict.get("position")
        action = self._index_action(tensordict.get("action"), A)
        n = self._numel
        flat = (position.reshape(-1) * A + action.reshape(-1))
        u = torch.rand((n, 2), generator=self._rng, device=self.device)
        nxt = (self._cdf.index_select(0, flat) <= u[:, :1]).sum(-1)
        label = (self._label_cdf.index_select(0, flat * S + nxt) <= u[:, 1:]).sum(-1)
        elapsed = tensordict.get("elapsed_steps") + 1
        truncated = (elapsed >= self._time_limit).unsqueeze(-1)
        nxt = nxt.view(self.batch_size)
        return self._output(observation=self.observe(nxt), position=nxt, label=label.view(self.batch_size),
                            elapsed_steps=elapsed, reward=self._zero_reward.clone(), done=truncated,
                            terminated=self._falses.clone(), truncated=truncated.clone())
