"""Count-based transition model of the surrogate teacher (paper §4.2, Eq. 3 and 5).

From abstracted transitions ``(s, a, s', σ)`` it keeps ``label_counts[s, a, s', σ]`` (so
``counts[s, a, s'] = N[s, a, s']`` is their sum over σ) and the start counts ``[S]``. The
estimate is

    T̂(s, a, s') = (N[s, a, s'] + α·[s' ∈ X(s)]) / Σ_{x ∈ X(s)} (N[s, a, x] + α)    for s' ∈ X(s),

where the smoothing support ``X(s)`` is every state (``support="all"``, Eq. 3 as printed) or
the states observed as successors of ``s`` under *any* action (``support="observed"``), so
that smoothing never teleports the agent to a cell it was never seen to reach from ``s``.
Every counted successor of ``s`` lies in ``X(s)``, so the formula is a distribution over ``X(s)``.

Decisions where the paper is silent (documented in ``docs/surrogate.md``):

* a pair ``(s, a)`` whose denominator is 0 (never visited with ``α = 0``, or ``s`` never left
  under ``support="observed"``) is a **self-loop**: T̂(s, a, ·) = δ_s, label 0;
* the label of a step is drawn from the empirical label distribution of ``(s, a, s')``; a
  transition that only smoothing makes possible (no counts) emits label 0.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import torch
from tensordict import TensorDictBase

from torchrl_automaton._atomic import torch_load_safe, torch_save_atomic
from torchrl_automaton.surrogate.abstraction import Abstraction, Identity, abstraction_from_dict

__all__ = ["SUPPORTS", "LabelledSteps", "TransitionModel"]

#: valid ``support`` values
SUPPORTS = ("all", "observed")
_FORMAT, _VERSION = "torchrl_automaton.transition_model", 1


class LabelledSteps(Protocol):
    """What :meth:`TransitionModel.from_dataset` counts: an
    :class:`~torchrl_automaton.data.OfflineDataset`, or anything with its attributes (this
    layer does not import ``data``)."""

    meta: dict[str, Any]
    steps: TensorDictBase
    alphabet: tuple[str, ...]
    num_episodes: int
    num_steps: int

    def start_positions(self) -> torch.Tensor: ...


def _check_alpha(alpha) -> float:
    if isinstance(alpha, bool) or not isinstance(alpha, (int, float)):
        raise TypeError(f"alpha must be a real number >= 0, got {type(alpha).__name__}")
    if not alpha >= 0 or alpha == float("inf"):
        raise ValueError(f"alpha must be a finite number >= 0, got {alpha}")
    return float(alpha)


def _check_support(support) -> str:
    if support not in SUPPORTS:
        raise ValueError(f"support must be one of {SUPPORTS}, got {support!r}")
    return support


class TransitionModel:
    """Transition and label counts over abstract states/actions, with Laplace smoothing.

    Args:
        label_counts: long ``[S, A, S, Σ]``, transitions ``(s, a, s')`` that emitted ``σ``.
        start_counts: long ``[S]``, episodes that started in each abstract state.
        alphabet: the ``Σ`` event names, index 0 ``"none"``.
        alpha: Laplace α ≥ 0.
        support: ``"all"`` or ``"observed"`` (see the module docstring).
        grid_shape: ``(H, W)`` if the abstract states are the cells of a grid.
        info: JSON-able provenance (source env, abstractions, dataset size), saved with the model.

    Example:
        >>> import torch
        >>> from torchrl_automaton.surrogate import TransitionModel
        >>> # 2 states, 1 action: from 0 the data went to 1 three times, to 0 once (label 1)
        >>> model = TransitionModel.from_transitions(
        ...     states=torch.tensor([0, 0, 0, 0]), actions=torch.tensor([0, 0, 0, 0]),
        ...     next_states=torch.tensor([1, 1, 1, 0]), labels=torch.tensor([0, 0, 0, 1]),
        ...     starts=torch.tensor([0]), num_states=2, num_actions=1, alphabet=("none", "a"))
        >>> model.probabilities()[0, 0].tolist()
        [0.25, 0.75]
        >>> model.with_smoothing(alpha=1.0).probabilities()[0, 0].tolist()
        [0.3333333333333333, 0.6666666666666666]
        >>> model.probabilities()[1, 0].tolist()   # never visited: self-loop
        [0.0, 1.0]
    """

    def __init__(
        self,
        label_counts: torch.Tensor,
        start_counts: torch.Tensor,
        alphabet: Sequence[str],
        *,
        alpha: float = 0.0,
        support: str = "observed",
        grid_shape: Sequence[int] | None = None,
        info: Mapping[str, Any] | None = None,
    ) -> None:
        if not isinstance(label_counts, torch.Tensor) or label_counts.dtype != torch.long or label_counts.ndim != 4:
            raise TypeError("label_counts must be an int64 tensor [S, A, S, Σ]")
        S, A, S2, sigma = label_counts.shape
        if S != S2 or S < 1 or A < 1:
            raise ValueError(f"label_counts must be [S, A, S, Σ] with S, A >= 1, got {tuple(label_counts.shape)}")
        if isinstance(alphabet, str) or len(alphabet) != sigma or not all(isinstance(a, str) for a in alphabet):
            raise ValueError(f"alphabet must name the {sigma} label symbols, got {alphabet!r}")
        if not isinstance(start_counts, torch.Tensor) or start_counts.dtype != torch.long or start_counts.shape != (S,):
            raise TypeError(f"start_counts must be an int64 tensor [{S}]")
        if bool((label_counts < 0).any()) or bool((start_counts < 0).any()):
            raise ValueError("counts must be non-negative")
        if int(start_counts.sum()) == 0:
            raise ValueError("start_counts is all zero: the model needs at least one episode start")
        if grid_shape is not None:
            grid_shape = tuple(int(g) for g in grid_shape)
            if len(grid_shape) != 2 or grid_shape[0] * grid_shape[1] != S:
                raise ValueError(f"grid_shape {grid_shape} does not have S={S} cells")
        self.label_counts = label_counts.cpu()
        self.start_counts = start_counts.cpu()
        self.alphabet = tuple(alphabet)
        self.alpha = _check_alpha(alpha)
        self.support = _check_support(support)
        self.grid_shape = grid_shape
        self.info = dict(info or {})

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_transitions(
        cls,
        states: torch.Tensor,
        actions: torch.Tensor,
        next_states: torch.Tensor,
        labels: torch.Tensor,
        starts: torch.Tensor,
        num_states: int,
        num_actions: int,
        alphabet: Sequence[str],
        **kwargs,
    ) -> TransitionModel:
        """Count abstract transitions (four equally long index tensors) and start states.

        ``kwargs`` go to the constructor (``alpha``, ``support``, ``grid_shape``, ``info``).
        """
        sigma = len(alphabet)
        checks = (("states", states, num_states), ("actions", actions, num_actions),
                  ("next_states", next_states, num_states), ("labels", labels, sigma),
                  ("starts", starts, num_states))
        flat = []
        for name, t, bound in checks:
            if not isinstance(t, torch.Tensor) or t.is_floating_point() or t.dtype == torch.bool:
                raise TypeError(f"{name} must be an integer tensor")
            t = t.reshape(-1).long().cpu()
            if t.numel() and (int(t.min()) < 0 or int(t.max()) >= bound):
                raise ValueError(f"{name} must lie in [0, {bound}), got [{int(t.min())}, {int(t.max())}]")
            flat.append(t)
        s, a, s2, lab, st = flat
        if not (len(s) == len(a) == len(s2) == len(lab)):
            raise ValueError(f"states, actions, next_states and labels must have one entry per transition, got "
                             f"{len(s)}, {len(a)}, {len(s2)}, {len(lab)}")
        index = ((s * num_actions + a) * num_states + s2) * sigma + lab
        size = num_states * num_actions * num_states * sigma
        label_counts = torch.bincount(index, minlength=size).view(num_states, num_actions, num_states, sigma)
        start_counts = torch.bincount(st, minlength=num_states)
        return cls(label_counts, start_counts, alphabet, **kwargs)

    @classmethod
    def from_dataset(
        cls,
        dataset: LabelledSteps,
        state_abstraction: Abstraction | None = None,
        action_abstraction: Abstraction | None = None,
        *,
        alpha: float = 0.0,
        support: str = "observed",
        info: Mapping[str, Any] | None = None,
    ) -> TransitionModel:
        """Counts of an :class:`~torchrl_automaton.data.OfflineDataset` under φ_s, φ_a.

        Without an abstraction, grid positions (actions) are taken as they are
        (:class:`Identity` over the dataset's cells / discrete actions); continuous positions
        or actions need one. The abstractions and the dataset's provenance go into ``info``.

        Example:
            >>> from torchrl_automaton.data import collect_dataset
            >>> from torchrl_automaton.surrogate import GridCoarsening, TransitionModel
            >>> data = collect_dataset("dungeon_quest", num_episodes=20, batch_size=20)
            >>> model = TransitionModel.from_dataset(data, GridCoarsening((10, 10), 2))
            >>> model.num_states, model.num_actions, model.num_transitions == data.num_steps
            (25, 4, True)
        """
        meta = dataset.meta
        if state_abstraction is None:
            n = meta["position"].get("n")
            if n is None:
                raise ValueError("continuous positions need a state_abstraction (e.g. GridDiscretization)")
            state_abstraction = Identity(n, meta.get("grid_shape"))
        if action_abstraction is None:
            if meta["action"]["kind"] != "discrete":
                raise ValueError("continuous actions need an action_abstraction (e.g. PrototypeActions)")
            action_abstraction = Identity(meta["action"]["n"])
        for name, phi in (("state_abstraction", state_abstraction), ("action_abstraction", action_abstraction)):
            if not isinstance(phi, Abstraction):
                raise TypeError(f"{name} must be an Abstraction, got {type(phi).__name__}")
        steps = dataset.steps
        plain = lambda key: steps.get(key).as_subclass(torch.Tensor)  # noqa: E731
        provenance = {
            "dataset": {k: meta.get(k) for k in ("env", "role", "seed", "behaviour")}
            | {"episodes": dataset.num_episodes, "steps": dataset.num_steps},
            "state_abstraction": state_abstraction.to_dict(),
            "action_abstraction": action_abstraction.to_dict(),
        }
        return cls.from_transitions(
            state_abstraction(plain("position")),
            action_abstraction(plain("action")),
            state_abstraction(plain(("next", "position"))),
            plain("label"),
            state_abstraction(dataset.start_positions().as_subclass(torch.Tensor)),
            state_abstraction.size,
            action_abstraction.size,
            dataset.alphabet,
            alpha=alpha,
            support=support,
            grid_shape=state_abstraction.grid_shape,
            info=provenance | dict(info or {}),
        )

    def with_smoothing(self, alpha: float | None = None, support: str | None = None) -> TransitionModel:
        """The same counts with another α and/or support."""
        return TransitionModel(self.label_counts, self.start_counts, self.alphabet,
                               alpha=self.alpha if alpha is None else alpha,
                               support=self.support if support is None else support,
                               grid_shape=self.grid_shape, info=self.info)

    # ------------------------------------------------------------------ views
    @property
    def num_states(self) -> int:
        """``S``, the number of abstract states."""
        return self.label_counts.shape[0]

    @property
    def num_actions(self) -> int:
        """``A``, the number of abstract actions."""
        return self.label_counts.shape[1]

    @property
    def counts(self) -> torch.Tensor:
        """Long ``[S, A, S]``: ``N[s, a, s']``."""
        return self.label_counts.sum(-1)

    @property
    def num_transitions(self) -> int:
        """Total number of counted transitions."""
        return int(self.label_counts.sum())

    @property
    def visited(self) -> torch.Tensor:
        """Bool ``[S, A]``: pairs the data shows at least once."""
        return self.counts.sum(-1) > 0

    def support_mask(self) -> torch.Tensor:
        """Bool ``[S, S]``: the smoothing support ``X(s)`` of every state."""
        if self.support == "all":
            return torch.ones(self.num_states, self.num_states, dtype=torch.bool)
        return self.counts.sum(1) > 0

    def probabilities(self) -> torch.Tensor:
        """Float64 ``[S, A, S]``: T̂ (rows with a zero denominator are self-loops)."""
        counts = self.counts.double()
        mass = counts + self.alpha * self.support_mask().unsqueeze(1).double()
        total = mass.sum(-1, keepdim=True)
        self_loop = torch.eye(self.num_states, dtype=torch.float64).unsqueeze(1).expand_as(mass)
        return torch.where(total > 0, mass / total.clamp_min(1e-300), self_loop)

    def label_probabilities(self) -> torch.Tensor:
        """Float64 ``[S, A, S, Σ]``: the label distribution of each transition (label 0 where
        the transition was never counted)."""
        counts = self.label_counts.double()
        total = counts.sum(-1, keepdim=True)
        none = torch.zeros(len(self.alphabet), dtype=torch.float64)
        none[0] = 1.0
        return torch.where(total > 0, counts / total.clamp_min(1), none)

    def start_distribution(self) -> torch.Tensor:
        """Float64 ``[S]``: the empirical start-state distribution."""
        start = self.start_counts.double()
        return start / start.sum()

    def __repr__(self) -> str:
        return (f"TransitionModel(states={self.num_states}, actions={self.num_actions}, "
                f"alphabet={self.alphabet}, transitions={self.num_transitions}, alpha={self.alpha}, "
                f"support={self.support!r}, visited={int(self.visited.sum())}/{self.visited.numel()})")

    def state_abstraction(self) -> Abstraction | None:
        """The φ_s recorded in ``info`` by :meth:`from_dataset` (``None`` if unknown)."""
        data = self.info.get("state_abstraction")
        return abstraction_from_dict(data) if data else None

    def action_abstraction(self) -> Abstraction | None:
        """The φ_a recorded in ``info`` by :meth:`from_dataset` (``None`` if unknown)."""
        data = self.info.get("action_abstraction")
        return abstraction_from_dict(data) if data else None

    # ------------------------------------------------------------------ disk
    def save(self, path: str | os.PathLike) -> None:
        """Write the model (counts, α, support, grid, info) to one file, atomically."""
        torch_save_atomic({
            "format": _FORMAT, "version": _VERSION,
            "label_counts": self.label_counts, "start_counts": self.start_counts,
            "alphabet": list(self.alphabet), "alpha": self.alpha, "support": self.support,
            "grid_shape": list(self.grid_shape) if self.grid_shape else None, "info": self.info,
        }, path)

    @classmethod
    def load(cls, path: str | os.PathLike) -> TransitionModel:
        """Read a model written by :meth:`save`; a missing, corrupt or foreign file raises ``ValueError``.

        Example:
            >>> import tempfile, torch
            >>> from torchrl_automaton.surrogate import TransitionModel
            >>> model = TransitionModel(torch.ones(2, 1, 2, 1, dtype=torch.long), torch.tensor([1, 0]), ("none",))
            >>> with tempfile.TemporaryDirectory() as tmp:
            ...     model.save(f"{tmp}/model.pt")
            ...     again = TransitionModel.load(f"{tmp}/model.pt")
            >>> torch.equal(again.counts, model.counts)
            True
        """
        path = Path(path)
        data = torch_load_safe(path, "transition model file")
        if not isinstance(data, dict) or data.get("format") != _FORMAT:
            raise ValueError(f"{path} is not a transition model file (format {_FORMAT!r} expected)")
        if data.get("version") != _VERSION:
            raise ValueError(f"transition model {path} has version {data.get('version')!r}; expected {_VERSION}")
        try:
            return cls(data["label_counts"], data["start_counts"], data["alphabet"], alpha=data["alpha"],
                       support=data["support"], grid_shape=data["grid_shape"], info=data["info"])
        except (KeyError, TypeError, ValueError) as err:
            raise ValueError(f"corrupt transition model file {path}: {err}") from err
