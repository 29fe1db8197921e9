"""Behaviour policies for offline data collection: uniform random and a subgoal explorer.

Both are batched and draw every random number from a caller-owned ``torch.Generator``, so a
collection run is reproducible from one seed. The explorer exists because a uniform random
walk almost never completes a long ordered task (Dungeon Quest: key → chest → shield →
dragon); walking between labelled cells makes rare successes frequent enough that RPNI sees
accepting traces in a dataset of practical size.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any

import torch
from torchrl.data import Bounded, Categorical, OneHot, TensorSpec
from torchrl.envs import EnvBase

__all__ = [
    "BehaviourConfig",
    "ContinuousSubgoalExplorer",
    "GridSubgoalExplorer",
    "UniformPolicy",
    "subgoal_explorer",
]


def _check_probability(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise TypeError(f"{name} must be a real number in [0, 1], got {type(value).__name__}")
    if not 0.0 <= float(value) <= 1.0:
        raise ValueError(f"{name} must lie in [0, 1], got {value}")
    return float(value)


@dataclass(frozen=True)
class BehaviourConfig:
    """How the behaviour policy of a collection run is mixed.

    Attributes:
        explorer_fraction: fraction of the episodes driven by the subgoal explorer (the rest
            are uniform random); which episodes is drawn from the run's seed. The count is
            exact: ``round(explorer_fraction * num_episodes)``.
        epsilon: per-step probability that an explorer episode takes a uniform random action.

    Example:
        >>> from torchrl_automaton.data import BehaviourConfig
        >>> cfg = BehaviourConfig(explorer_fraction=0.5)
        >>> BehaviourConfig.from_dict(cfg.to_dict()) == cfg
        True
        >>> BehaviourConfig(epsilon=2.0)
        Traceback (most recent call last):
        ...
        ValueError: epsilon must lie in [0, 1], got 2.0
    """

    # defaults chosen by a sweep on Dungeon Quest (docs/surrogate.md): ε-random steps near
    # items produce repeated events (key, key), which RPNI needs to keep repeats as self-loops
    explorer_fraction: float = 0.75
    epsilon: float = 0.3

    def __post_init__(self) -> None:
        object.__setattr__(self, "explorer_fraction", _check_probability("explorer_fraction", self.explorer_fraction))
        object.__setattr__(self, "epsilon", _check_probability("epsilon", self.epsilon))

    def to_dict(self) -> dict[str, float]:
        """Plain dict (for JSON metadata and Hydra configs)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> BehaviourConfig:
        """Inverse of :meth:`to_dict`; unknown keys raise ``ValueError``."""
        unknown = sorted(set(data) - {"explorer_fraction", "epsilon"})
        if unknown:
            raise ValueError(f"unknown behaviour config keys {unknown}; expected explorer_fraction, epsilon")
        return cls(**dict(data))


class UniformPolicy:
    """Uniform random actions for a ``Categorical``, ``OneHot`` or ``Bounded`` action spec.

    Args:
        action_spec: the env's action spec (batched or unbatched; only the per-row shape and
            the bounds are used).

    Example:
        >>> import torch
        >>> from torchrl_automaton.data import UniformPolicy
        >>> from torchrl_automaton.envs import make_env
        >>> policy = UniformPolicy(make_env("dungeon_quest").action_spec_unbatched)
        >>> policy(5, torch.Generator().manual_seed(0)).shape
        torch.Size([5])
    """

    def __init__(self, action_spec: TensorSpec) -> None:
        if isinstance(action_spec, OneHot):
            self.kind, self.n = "onehot", int(action_spec.space.n)
        elif isinstance(action_spec, Categorical):
            self.kind, self.n = "index", int(action_spec.space.n)
        elif isinstance(action_spec, Bounded) and action_spec.dtype.is_floating_point:
            self.kind = "box"
            # the trailing dimension is the action vector; batch dims of the spec are dropped
            self.low = action_spec.space.low.reshape(-1, action_spec.shape[-1])[0].clone()
            self.high = action_spec.space.high.reshape(-1, action_spec.shape[-1])[0].clone()
            if not (torch.isfinite(self.low).all() and torch.isfinite(self.high).all()):
                raise ValueError("a Bounded action spec needs finite bounds for uniform sampling")
        else:
            raise TypeError(f"action_spec must be Categorical, OneHot or a float Bounded spec, "
                            f"got {type(action_spec).__name__}")
        self.dtype = action_spec.dtype

    def __call__(self, batch: int, generator: torch.Generator) -> torch.Tensor:
        """``batch`` random actions (long ``[batch]``, one-hot ``[batch, n]`` or float ``[batch, d]``)."""
        if self.kind == "index":
            return torch.randint(self.n, (batch,), generator=generator).to(self.dtype)
        if self.kind == "onehot":
            index = torch.randint(self.n, (batch,), generator=generator)
            return torch.nn.functional.one_hot(index, self.n).to(self.dtype)
        u = torch.rand((batch, self.low.numel()), generator=generator)
        return (self.low + u * (self.high - self.low)).to(self.dtype)

    def index(self, action: torch.Tensor) -> torch.Tensor:
        """Action indices of discrete actions (one-hot → argmax); continuous actions unchanged."""
        return action.argmax(-1) if self.kind == "onehot" else action


class GridSubgoalExplorer:
    """Walk along shortest paths towards randomly chosen target cells, with ε-random actions.

    Shortest-path distances to each target are precomputed from the true kernel
    ``next_cell[c, a]`` (a Bellman–Ford sweep, vectorised). Paths avoid the ``avoid`` cells
    other than the target where a detour exists, so walking to one labelled cell does not
    trigger the events of others on the way (a plant in OfficeWorld ends the episode). At run
    time each row takes a uniformly chosen action among those that reduce its distance to its
    target (ties between shortest paths are explored too). Targets are drawn with the
    ``weights`` (default uniform); on arrival a row draws a new target other than the one
    reached. Rows whose target is unreachable act uniformly.

    Args:
        next_cell: long ``[C, A]``, the successor cell of every (cell, action).
        targets: long ``[K]``, the target cells (``K >= 1``).
        epsilon: probability of a uniform random action per step.
        avoid: optional bool ``[C]``, cells not to pass through on the way to a target.
        weights: optional positive ``[K]``, relative probabilities of drawing each target.

    Example:
        >>> import torch
        >>> from torchrl_automaton.data import GridSubgoalExplorer
        >>> # a 1×4 corridor, actions 0 = left, 1 = right; target the right end
        >>> nxt = torch.tensor([[0, 1], [0, 2], [1, 3], [2, 3]])
        >>> explorer = GridSubgoalExplorer(nxt, torch.tensor([3]), epsilon=0.0)
        >>> g = torch.Generator().manual_seed(0)
        >>> explorer.begin(torch.ones(2, dtype=torch.bool), g)
        >>> explorer(torch.tensor([0, 2]), g).tolist()
        [1, 1]
    """

    def __init__(self, next_cell: torch.Tensor, targets: torch.Tensor, epsilon: float = 0.1,
                 avoid: torch.Tensor | None = None, weights: torch.Tensor | None = None) -> None:
        if not isinstance(next_cell, torch.Tensor) or next_cell.ndim != 2 or next_cell.is_floating_point():
            raise TypeError("next_cell must be an integer tensor [num_cells, num_actions]")
        if not isinstance(targets, torch.Tensor) or targets.ndim != 1 or targets.is_floating_point():
            raise TypeError("targets must be an integer tensor [K]")
        num_cells, num_actions = next_cell.shape
        if targets.numel() == 0:
            raise ValueError("targets must hold at least one cell")
        if targets.min() < 0 or targets.max() >= num_cells or next_cell.min() < 0 or next_cell.max() >= num_cells:
            raise ValueError(f"cells must lie in [0, {num_cells})")
        if avoid is None:
            avoid = torch.zeros(num_cells, dtype=torch.bool)
        elif not isinstance(avoid, torch.Tensor) or avoid.dtype != torch.bool or avoid.shape != (num_cells,):
            raise TypeError(f"avoid must be a bool tensor [{num_cells}]")
        if weights is None:
            weights = torch.ones(len(targets))
        elif (not isinstance(weights, torch.Tensor) or weights.shape != targets.shape
              or not bool((weights > 0).all())):
            raise ValueError(f"weights must be a positive tensor [{len(targets)}]")
        self.epsilon = _check_probability("epsilon", epsilon)
        self.num_cells, self.num_actions = num_cells, num_actions
        self.targets = targets.long().clone()
        self.weights = weights.double() / weights.double().sum()
        next_cell = next_cell.long()
        inf = num_cells + 1
        rows = torch.arange(len(targets))
        is_target = torch.zeros(len(targets), num_cells, dtype=torch.bool)
        is_target[rows, self.targets] = True

        def sweep(blocked: torch.Tensor) -> torch.Tensor:
            """Distances ``[K, C]`` to each target, passing through no ``blocked`` cell."""
            dist = torch.full((len(targets), num_cells), inf, dtype=torch.long)
            dist[rows, self.targets] = 0
            for _ in range(num_cells):
                through = torch.where(blocked, inf, dist)
                relaxed = torch.minimum(dist, through[:, next_cell].min(-1).values + 1)
                if torch.equal(relaxed, dist):
                    break
                dist = relaxed
            return torch.where(blocked, inf, dist)

        blocked = avoid.unsqueeze(0) & ~is_target
        detour = sweep(blocked)
        plain = sweep(torch.zeros_like(blocked))
        # a start cell that is itself blocked can still leave: its own distance is the best next hop
        detour_from = torch.minimum(detour, detour[:, next_cell].min(-1).values + 1)
        detour_from = torch.where(is_target, 0, detour_from)
        use_detour = detour_from < inf
        dist = torch.where(use_detour, detour_from, plain)
        self.distance = torch.where(dist >= inf, -1, dist)
        succ = torch.where(use_detour.unsqueeze(-1), detour[:, next_cell], plain[:, next_cell])  # [K, C, A]
        good = (succ == (dist - 1).unsqueeze(-1)) & (dist < inf).unsqueeze(-1) & (dist > 0).unsqueeze(-1)
        # flat [K*C, A] float mask: one index_select per step picks every row's good actions
        self._good = good.reshape(-1, num_actions).float()
        self._has_good = good.any(-1).reshape(-1)
        self._next_cell = next_cell
        self._avoid = avoid.clone()
        self.target = torch.zeros(0, dtype=torch.long)
        self.previous = torch.zeros(0, dtype=torch.long)

    def _draw(self, shape: torch.Size, generator: torch.Generator, exclude: torch.Tensor | None = None) -> torch.Tensor:
        weights = self.weights.expand(*shape, len(self.targets)).clone()
        if exclude is not None and len(self.targets) > 1:
            weights.scatter_(-1, exclude.unsqueeze(-1), 0.0)
        return torch.multinomial(weights.reshape(-1, len(self.targets)), 1, generator=generator).view(shape)

    def begin(self, rows: torch.Tensor, generator: torch.Generator) -> None:
        """Start new episodes on the rows of the bool mask ``rows`` (``[B]``): fresh targets."""
        if self.target.shape != rows.shape:
            self.target = torch.zeros(rows.shape, dtype=torch.long)
            self.previous = torch.full(rows.shape, -1, dtype=torch.long)
        self.target = torch.where(rows, self._draw(rows.shape, generator), self.target)
        self.previous = torch.where(rows, -1, self.previous)

    def __call__(self, position: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        """Long ``[B]`` actions for the cells ``position`` ``[B]``."""
        if position.shape != self.target.shape:
            raise ValueError(f"position must have shape {tuple(self.target.shape)} (call begin first), "
                             f"got {tuple(position.shape)}")
        arrived = position == self.targets[self.target]
        if len(self.targets) > 1 and bool(arrived.any()):
            self.previous = torch.where(arrived, self.targets[self.target], self.previous)
            self.target = torch.where(arrived, self._draw(position.shape, generator, exclude=self.target),
                                      self.target)
        flat = self.target * self.num_cells + position
        scores = torch.rand((len(position), self.num_actions), generator=generator)
        good = self._good.index_select(0, flat)
        greedy = (scores * good).argmax(-1)
        # random steps stay off the other labelled cells too, but may re-enter the cell just
        # reached: repeated events (key, key) are data RPNI needs, stray ones (a plant) are not
        successors = self._next_cell.index_select(0, position)
        allowed = ~self._avoid[successors] | (successors == self.targets[self.target].unsqueeze(-1)) \
            | (successors == self.previous.unsqueeze(-1))
        uniform = (scores * allowed).argmax(-1)
        uniform = torch.where(allowed.any(-1), uniform,
                              (scores[:, 0] * self.num_actions).long().clamp_max(self.num_actions - 1))
        explore = torch.rand(len(position), generator=generator) < self.epsilon
        use_uniform = explore | ~self._has_good.index_select(0, flat)
        return torch.where(use_uniform, uniform, greedy)


class ContinuousSubgoalExplorer:
    """Head straight for randomly chosen target points (disc centres), with ε-random actions.

    The action is the direction to the target scaled so that the env's move
    ``max_step · a / max(1, ‖a‖)`` lands exactly on the target when it is within one step.
    A target is reached when the position is within ``radius`` of it; the next target is a
    different one.

    Args:
        targets: float ``[K, d]`` target points.
        radius: arrival distance.
        max_step: the env's longest move per step.
        epsilon: probability of a uniform random action (in ``[-1, 1]^d``) per step.

    Example:
        >>> import torch
        >>> from torchrl_automaton.data import ContinuousSubgoalExplorer
        >>> explorer = ContinuousSubgoalExplorer(torch.tensor([[3.0, 0.0]]), radius=0.5,
        ...                                      max_step=0.5, epsilon=0.0)
        >>> g = torch.Generator().manual_seed(0)
        >>> explorer.begin(torch.ones(1, dtype=torch.bool), g)
        >>> explorer(torch.tensor([[0.0, 0.0]]), g).tolist()
        [[1.0, 0.0]]
    """

    def __init__(self, targets: torch.Tensor, radius: float, max_step: float, epsilon: float = 0.3) -> None:
        if not isinstance(targets, torch.Tensor) or targets.ndim != 2 or not targets.is_floating_point():
            raise TypeError("targets must be a float tensor [K, d]")
        if targets.shape[0] == 0:
            raise ValueError("targets must hold at least one point")
        for name, value in (("radius", radius), ("max_step", max_step)):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not value > 0:
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        self.targets = targets.float().clone()
        self.radius, self.max_step = float(radius), float(max_step)
        self.epsilon = _check_probability("epsilon", epsilon)
        self.target = torch.zeros(0, dtype=torch.long)

    def begin(self, rows: torch.Tensor, generator: torch.Generator) -> None:
        """Start new episodes on the rows of the bool mask ``rows`` (``[B]``): fresh targets."""
        if self.target.shape != rows.shape:
            self.target = torch.zeros(rows.shape, dtype=torch.long)
        fresh = torch.randint(len(self.targets), rows.shape, generator=generator)
        self.target = torch.where(rows, fresh, self.target)

    def __call__(self, position: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        """Float ``[B, d]`` actions in ``[-1, 1]^d`` for positions ``[B, d]``."""
        if position.shape[:1] != self.target.shape:
            raise ValueError(f"position must have {len(self.target)} rows (call begin first), "
                             f"got shape {tuple(position.shape)}")
        k = len(self.targets)
        gap = self.targets[self.target] - position
        arrived = torch.linalg.vector_norm(gap, dim=-1) < self.radius
        if k > 1 and bool(arrived.any()):
            hop = torch.randint(1, k, self.target.shape, generator=generator)
            self.target = torch.where(arrived, (self.target + hop) % k, self.target)
            gap = self.targets[self.target] - position
        norm = torch.linalg.vector_norm(gap, dim=-1, keepdim=True).clamp_min(self.max_step)
        greedy = (gap / norm).clamp(-1.0, 1.0)
        uniform = torch.rand(position.shape, generator=generator) * 2 - 1
        explore = torch.rand(len(position), 1, generator=generator) < self.epsilon
        return torch.where(explore, uniform, greedy)


def subgoal_explorer(env: EnvBase, epsilon: float = 0.3) -> GridSubgoalExplorer | ContinuousSubgoalExplorer:
    """The subgoal explorer of a benchmark env (``GridEnv`` or ``ContinuousEnv``).

    Grid targets are the cells whose entry emits a nonzero label (read off the env's true
    kernel); continuous targets are the item disc centres. A ``TransformedEnv`` is unwrapped.

    Example:
        >>> from torchrl_automaton.data import subgoal_explorer
        >>> from torchrl_automaton.envs import make_env
        >>> explorer = subgoal_explorer(make_env("dungeon_quest"))
        >>> explorer.targets.tolist()   # key, shield, chest, dragon cells
        [9, 50, 65, 99]
    """
    from torchrl_automaton.envs.continuous import MAX_STEP, RADIUS, ContinuousEnv
    from torchrl_automaton.envs.grid import GridEnv

    base = getattr(env, "base_env", env)
    if isinstance(base, GridEnv):
        nxt, lab = base.transition_table().cpu(), base.label_table().cpu()
        entered = nxt[lab != 0]
        symbol_of_cell = torch.zeros(base.num_cells, dtype=torch.long)
        symbol_of_cell[entered] = lab[lab != 0]
        targets = torch.unique(entered)
        if targets.numel() == 0:
            raise ValueError(f"{base.name}: no labelled cells to explore towards")
        # each symbol equally likely, whatever its number of cells (six plants must not make
        # OfficeWorld's explorer head for a plant nearly half of the time)
        symbols = symbol_of_cell[targets]
        weights = 1.0 / torch.bincount(symbols)[symbols].double()
        return GridSubgoalExplorer(nxt, targets, epsilon, avoid=symbol_of_cell != 0, weights=weights)
    if isinstance(base, ContinuousEnv):
        return ContinuousSubgoalExplorer(base.dynamics.centers.cpu(), RADIUS, MAX_STEP, epsilon)
    raise TypeError(f"subgoal_explorer needs a GridEnv or ContinuousEnv (possibly transformed), "
                    f"got {type(base).__name__}")

