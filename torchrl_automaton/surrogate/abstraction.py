"""Abstractions φ_s, φ_a (paper §4.2): maps from env states/actions onto small finite sets.

Each abstraction is a small object: ``__call__`` maps a batched tensor (any leading shape)
to long indices in ``[0, size)``, ``size`` is the number of abstract values, and
``to_dict``/:func:`abstraction_from_dict` let a transition model record which abstraction
built it. State abstractions onto a grid also have ``grid_shape`` (the surrogate's
observation is one-hot row ⊕ one-hot column, like the grid envs').

Grid convention (as in :mod:`torchrl_automaton.envs`): a cell's flat index is
``row * W + col`` with row 0 at the *top*; on the continuous plane ``y`` points up, so the top
row holds the largest ``y``. Action prototypes follow the grid actions' order: 0 up (+y),
1 down (−y), 2 left (−x), 3 right (+x).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import torch

__all__ = [
    "Abstraction",
    "GridCoarsening",
    "GridDiscretization",
    "Identity",
    "PrototypeActions",
    "abstraction_from_dict",
]


def _positive_int(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise TypeError(f"{name} must be an int, got {type(value).__name__}")
    if value < 1:
        raise ValueError(f"{name} must be >= 1, got {value}")
    return value


def _pair(name: str, value) -> tuple[int, int]:
    if isinstance(value, int) and not isinstance(value, bool):
        value = _positive_int(name, value)
        return value, value
    if not isinstance(value, (tuple, list)) or len(value) != 2:
        raise TypeError(f"{name} must be an int or a pair of ints, got {value!r}")
    return _positive_int(f"{name}[0]", value[0]), _positive_int(f"{name}[1]", value[1])


def _check_index(x, size: int, what: str) -> torch.Tensor:
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"{what} must be a torch.Tensor, got {type(x).__name__}")
    if x.is_floating_point() or x.is_complex() or x.dtype == torch.bool:
        raise TypeError(f"{what} must be an integer tensor of indices, got {x.dtype}")
    if x.numel():
        low, high = (int(v) for v in x.aminmax())
        if low < 0 or high >= size:
            raise ValueError(f"{what} must lie in [0, {size}), got values in [{low}, {high}]")
    return x.long()


class Abstraction:
    """Base class: ``size`` abstract values, ``__call__`` on batched tensors, serialisable.

    Subclasses set ``kind``, ``size`` (and ``grid_shape`` for grids) and implement
    ``__call__`` and ``to_dict``; equality compares ``to_dict()``.

    Example:
        >>> from torchrl_automaton.surrogate import Abstraction, GridCoarsening
        >>> phi = GridCoarsening((4, 4), 2)
        >>> isinstance(phi, Abstraction), phi.size, phi == GridCoarsening((4, 4), (2, 2))
        (True, 4, True)
    """

    kind: str = "abstract"
    size: int
    grid_shape: tuple[int, int] | None = None

    def __call__(self, x: torch.Tensor) -> torch.Tensor:  # pragma: no cover - interface
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:  # pragma: no cover - interface
        raise NotImplementedError

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Abstraction) and self.to_dict() == other.to_dict()

    def __hash__(self) -> int:
        return hash(repr(sorted(self.to_dict().items())))

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.to_dict().items() if k != "kind")
        return f"{type(self).__name__}({args})"


class Identity(Abstraction):
    """φ(x) = x on indices ``[0, size)`` (validated), e.g. the teacher map's own cells.

    Args:
        size: number of values.
        grid_shape: ``(H, W)`` with ``H * W == size`` if the indices are grid cells.

    Example:
        >>> import torch
        >>> from torchrl_automaton.surrogate import Identity
        >>> phi = Identity(25, grid_shape=(5, 5))
        >>> phi(torch.tensor([0, 24])).tolist(), phi.size
        ([0, 24], 25)
        >>> phi(torch.tensor([25]))
        Traceback (most recent call last):
        ...
        ValueError: input of Identity(25) must lie in [0, 25), got values in [25, 25]
    """

    kind = "identity"

    def __init__(self, size: int, grid_shape: Sequence[int] | None = None) -> None:
        self.size = _positive_int("size", size)
        if grid_shape is not None:
            grid_shape = _pair("grid_shape", tuple(grid_shape))
            if grid_shape[0] * grid_shape[1] != size:
                raise ValueError(f"grid_shape {grid_shape} has {grid_shape[0] * grid_shape[1]} cells, not size={size}")
        self.grid_shape = grid_shape

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        return _check_index(x, self.size, f"input of Identity({self.size})")

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "size": self.size,
                "grid_shape": list(self.grid_shape) if self.grid_shape else None}


class GridCoarsening(Abstraction):
    """Merge ``factor × factor`` blocks of a grid's cells (10×10 → 5×5 with factor 2).

    Fine cell ``(r, c)`` goes to coarse cell ``(r // fr, c // fc)``; the coarse grid is
    ``ceil(H / fr) × ceil(W / fc)``, so when a side is not divisible the last coarse row
    (column) covers the remaining ``H mod fr`` fine rows.

    Args:
        grid_shape: the fine ``(H, W)``.
        factor: an int, or ``(fr, fc)`` per axis.

    Example:
        >>> import torch
        >>> from torchrl_automaton.surrogate import GridCoarsening
        >>> phi = GridCoarsening((10, 10), 2)
        >>> phi.grid_shape, phi(torch.tensor([0, 11, 99])).tolist()
        ((5, 5), [0, 0, 24])
        >>> GridCoarsening((9, 12), 2).grid_shape   # 9 rows: the last coarse row is one fine row
        (5, 6)
    """

    kind = "grid_coarsening"

    def __init__(self, grid_shape: Sequence[int], factor: int | Sequence[int]) -> None:
        self.fine_shape = _pair("grid_shape", tuple(grid_shape) if not isinstance(grid_shape, int) else grid_shape)
        self.factor = _pair("factor", tuple(factor) if not isinstance(factor, int) else factor)
        (H, W), (fr, fc) = self.fine_shape, self.factor
        self.grid_shape = (-(-H // fr), -(-W // fc))
        self.size = self.grid_shape[0] * self.grid_shape[1]
        cells = torch.arange(H * W)
        self.table = (cells // W // fr) * self.grid_shape[1] + (cells % W) // fc

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        x = _check_index(x, self.table.numel(), f"input of GridCoarsening{self.fine_shape}")
        return self.table.to(x.device)[x]

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "grid_shape": list(self.fine_shape), "factor": list(self.factor)}


class GridDiscretization(Abstraction):
    """Cells of an ``H × W`` grid laid over a box of the plane: float ``[..., 2]`` → long ``[...]``.

    Column ``floor((x − x_low) / cell_width)``, row ``floor((y_high − y) / cell_height)`` (row 0
    at the top, as :meth:`ContinuousEnv.discretize <torchrl_automaton.envs.ContinuousEnv.discretize>`);
    points on or outside the border go to the nearest border cell.

    Args:
        grid_shape: ``(H, W)``.
        low, high: the box's ``(x, y)`` corners (default the 10 × 10 plane).

    Example:
        >>> import torch
        >>> from torchrl_automaton.surrogate import GridDiscretization
        >>> phi = GridDiscretization((5, 5))
        >>> phi(torch.tensor([[0.5, 9.5], [9.9, 0.1], [10.0, 10.0]])).tolist()
        [0, 24, 4]
    """

    kind = "grid_discretization"

    def __init__(self, grid_shape: Sequence[int], low: Sequence[float] = (0.0, 0.0),
                 high: Sequence[float] = (10.0, 10.0)) -> None:
        self.grid_shape = _pair("grid_shape", tuple(grid_shape) if not isinstance(grid_shape, int) else grid_shape)
        for name, value in (("low", low), ("high", high)):
            if len(value) != 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
                raise TypeError(f"{name} must be a pair of numbers (x, y), got {value!r}")
        self.low, self.high = (float(low[0]), float(low[1])), (float(high[0]), float(high[1]))
        if not (self.high[0] > self.low[0] and self.high[1] > self.low[1]):
            raise ValueError(f"high {self.high} must exceed low {self.low} on both axes")
        self.size = self.grid_shape[0] * self.grid_shape[1]

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        if not isinstance(x, torch.Tensor) or not x.is_floating_point():
            raise TypeError(f"input of GridDiscretization must be a float tensor [..., 2], got "
                            f"{type(x).__name__ if not isinstance(x, torch.Tensor) else x.dtype}")
        if x.shape[-1:] != (2,):
            raise ValueError(f"input of GridDiscretization must have a trailing dimension of 2 (x, y), "
                             f"got shape {tuple(x.shape)}")
        H, W = self.grid_shape
        col = ((x[..., 0] - self.low[0]) * (W / (self.high[0] - self.low[0]))).floor().long().clamp(0, W - 1)
        row = ((self.high[1] - x[..., 1]) * (H / (self.high[1] - self.low[1]))).floor().long().clamp(0, H - 1)
        return row * W + col

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "grid_shape": list(self.grid_shape), "low": list(self.low),
                "high": list(self.high)}


class PrototypeActions(Abstraction):
    """Nearest of ``K`` prototype actions (Euclidean; ties go to the lowest index).

    Args:
        prototypes: float ``[K, d]``.

    Example:
        >>> import torch
        >>> from torchrl_automaton.surrogate import PrototypeActions
        >>> phi = PrototypeActions.grid_directions()    # up (+y), down, left, right
        >>> phi(torch.tensor([[0.1, 0.9], [-1.0, 0.2], [0.3, -0.5], [0.7, 0.6]])).tolist()
        [0, 2, 1, 3]
    """

    kind = "prototype_actions"

    def __init__(self, prototypes: torch.Tensor | Sequence[Sequence[float]]) -> None:
        prototypes = torch.as_tensor(prototypes, dtype=torch.float32)
        if prototypes.ndim != 2 or prototypes.shape[0] < 1:
            raise ValueError(f"prototypes must be a [K, d] table with K >= 1, got shape {tuple(prototypes.shape)}")
        self.prototypes = prototypes.clone()
        self.size = prototypes.shape[0]

    @classmethod
    def grid_directions(cls) -> PrototypeActions:
        """The four grid moves as unit vectors of the plane, in grid action order."""
        return cls([[0.0, 1.0], [0.0, -1.0], [-1.0, 0.0], [1.0, 0.0]])

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        d = self.prototypes.shape[1]
        if not isinstance(x, torch.Tensor) or not x.is_floating_point():
            raise TypeError(f"input of PrototypeActions must be a float tensor [..., {d}]")
        if x.shape[-1:] != (d,):
            raise ValueError(f"input of PrototypeActions must have a trailing dimension of {d}, got {tuple(x.shape)}")
        # ‖x − p‖² minus the per-row constant ‖x‖², in float64: for short actions the
        # direct difference loses the ordering to float32 cancellation
        protos = self.prototypes.to(x.device, torch.float64)
        score = (protos * protos).sum(-1) - 2.0 * (x.double() @ protos.T)
        return score.argmin(-1)

    def to_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "prototypes": self.prototypes.tolist()}


_KINDS = {cls.kind: cls for cls in (Identity, GridCoarsening, GridDiscretization, PrototypeActions)}


def abstraction_from_dict(data: Mapping[str, Any]) -> Abstraction:
    """Rebuild an abstraction from its ``to_dict()``.

    Example:
        >>> from torchrl_automaton.surrogate import GridCoarsening, abstraction_from_dict
        >>> phi = GridCoarsening((10, 10), 2)
        >>> abstraction_from_dict(phi.to_dict()) == phi
        True
    """
    if not isinstance(data, Mapping) or data.get("kind") not in _KINDS:
        raise ValueError(f"abstraction dict must have a 'kind' in {sorted(_KINDS)}, got {data!r}")
    args = {k: v for k, v in data.items() if k != "kind"}
    return _KINDS[data["kind"]](**args)
