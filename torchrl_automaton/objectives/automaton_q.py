"""The automaton-level Q table distilled from a teacher: ``Q_avg[ω, σ]`` and ``N_teacher[ω, σ]``.

``Q_avg[ω, σ]`` is the mean of the teacher's ``Q(s, ω, a_taken)`` over the teacher's experience
whose automaton transition was ``(ω, σ)``: ω the automaton state *before* the step (the root
``"automaton_state"`` written by :class:`~torchrl_automaton.transforms.AutomatonTransform`) and
σ the step's label (``("next", "label")``). ``counts[ω, σ]`` is the number of such samples; a
pair with count 0 was never seen and gets no weight in distillation (β = 0).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase
from tensordict.utils import NestedKey, unravel_key

from torchrl_automaton._atomic import torch_load_safe, torch_save_atomic

__all__ = ["AutomatonQ"]

_FORMAT = "torchrl_automaton.AutomatonQ"
_VERSION = 1


def _check_index(name: str, values: torch.Tensor, size: int, batch_shape: torch.Size) -> torch.Tensor:
    """An index entry ``[*B]`` / ``[*B, 1]`` (or one-hot ``[*B, size]``) as a flat long tensor."""
    if not isinstance(values, torch.Tensor):
        raise TypeError(f"{name} must be a tensor, got {type(values).__name__}")
    if values.shape == batch_shape + (1,):
        values = values.squeeze(-1)
    elif values.shape == batch_shape + (size,) and size > 1:
        # One-hot, as GymEnv writes a Discrete space.
        valid = bool(((values == 0) | (values == 1)).all()) and bool((values.long().sum(-1) == 1).all())
        if not valid:
            raise ValueError(f"{name} looks one-hot (last dim {size}) but is not a valid one-hot")
        values = values.long().argmax(-1)
    if values.shape != batch_shape:
        raise ValueError(
            f"{name} must have shape {list(batch_shape)} (or [..., 1], or one-hot [..., {size}]), "
            f"got {list(values.shape)}"
        )
    if values.dtype.is_floating_point or values.dtype == torch.bool or values.is_complex():
        raise TypeError(f"{name} must have an integer dtype, got {values.dtype}")
    values = values.reshape(-1)
    if values.numel():
        # One reduction and one host sync: this runs on every training batch.
        low, high = torch.aminmax(values).__iter__()
        low, high = int(low), int(high)
        if low < 0 or high >= size:
            raise ValueError(f"{name} must lie in [0, {size}), got values in [{low}, {high}]")
    return values if values.dtype == torch.long else values.long()


class AutomatonQ:
    """The teacher's Q-values averaged per automaton transition: ``q_avg[Q, Σ]``, ``counts[Q, Σ]``.

    Built from experience with :meth:`from_experience` (evaluates the teacher's Q-network on a
    batch, e.g. ``replay_buffer[:]`` or a stack of rollouts, chunk by chunk) or streamed with
    :meth:`update`; saved and loaded with :meth:`save` / :meth:`load`. Sums are kept in float64
    so that streaming many chunks does not drift.

    Args:
        q_avg: float ``[Q, Σ]``, the mean teacher Q of each ``(ω, σ)``; must be 0 where
            ``counts`` is 0 and finite everywhere.
        counts: integer ``[Q, Σ]``, the number of teacher samples of each ``(ω, σ)`` (≥ 0).
        alphabet: optional names of the Σ symbols (index 0 = ``"none"``), used by
            :meth:`to_table` and ``str``.

    Example:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> aq = AutomatonQ.zeros(num_states=2, alphabet_size=3, alphabet=("none", "key", "door"))
        >>> batch = TensorDict({
        ...     "automaton_state": torch.tensor([0, 0, 1, 0]),
        ...     ("next", "label"): torch.tensor([1, 1, 2, 0]),
        ... }, batch_size=[4])
        >>> aq.update(batch, torch.tensor([1.0, 3.0, 5.0, -1.0]))
        >>> aq.q_avg
        tensor([[-1.,  2.,  0.],
                [ 0.,  0.,  5.]])
        >>> aq.counts
        tensor([[1, 2, 0],
                [0, 0, 1]])
        >>> print(aq)
        AutomatonQ: Q_avg (count) per automaton state ω (rows) and symbol σ (columns)
        ω \\ σ        none         key        door
        0      -1.000 (1)   2.000 (2)           —
        1               —           —   5.000 (1)
    """

    def __init__(
        self,
        q_avg: torch.Tensor,
        counts: torch.Tensor,
        *,
        alphabet: Sequence[str] | None = None,
    ) -> None:
        if not isinstance(q_avg, torch.Tensor):
            raise TypeError(f"q_avg must be a tensor, got {type(q_avg).__name__}")
        if not isinstance(counts, torch.Tensor):
            raise TypeError(f"counts must be a tensor, got {type(counts).__name__}")
        if not q_avg.dtype.is_floating_point:
            raise TypeError(f"q_avg must have a floating dtype, got {q_avg.dtype}")
        if counts.dtype.is_floating_point or counts.dtype == torch.bool or counts.is_complex():
            raise TypeError(f"counts must have an integer dtype, got {counts.dtype}")
        if q_avg.ndim != 2:
            raise ValueError(f"q_avg must be 2-D [num_states, alphabet_size], got shape {list(q_avg.shape)}")
        if counts.shape != q_avg.shape:
            raise ValueError(
                f"counts must have the shape of q_avg {list(q_avg.shape)}, got {list(counts.shape)}"
            )
        if q_avg.shape[0] < 1 or q_avg.shape[1] < 1:
            raise ValueError(f"q_avg must have at least one state and one symbol, got {list(q_avg.shape)}")
        if bool((counts < 0).any()):
            raise ValueError("counts must be non-negative")
        if not bool(torch.isfinite(q_avg).all()):
            raise ValueError("q_avg must be finite (NaN/inf found)")
        if bool(((counts == 0) & (q_avg != 0)).any()):
            raise ValueError("q_avg must be 0 where counts is 0 (a pair never seen has no value)")
        self._counts = counts.detach().to(torch.long).clone()
        self._sum = q_avg.detach().to(torch.float64) * self._counts
        self.alphabet = self._check_alphabet(alphabet, q_avg.shape[1])

    @staticmethod
    def _check_alphabet(alphabet: Sequence[str] | None, size: int) -> tuple[str, ...] | None:
        if alphabet is None:
            return None
        alphabet = tuple(alphabet)
        if len(alphabet) != size or not all(isinstance(name, str) for name in alphabet):
            raise ValueError(f"alphabet must be {size} strings (one per symbol), got {alphabet!r}")
        return alphabet

    @classmethod
    def zeros(
        cls, num_states: int, alphabet_size: int, *, alphabet: Sequence[str] | None = None
    ) -> AutomatonQ:
        """An empty table (every count 0), to be filled with :meth:`update`."""
        for name, value in (("num_states", num_states), ("alphabet_size", alphabet_size)):
            if isinstance(value, bool) or not isinstance(value, int):
                raise TypeError(f"{name} must be an int, got {type(value).__name__}")
            if value < 1:
                raise ValueError(f"{name} must be >= 1, got {value}")
        shape = (num_states, alphabet_size)
        return cls(torch.zeros(shape), torch.zeros(shape, dtype=torch.long), alphabet=alphabet)

    # ------------------------------------------------------------------ tables
    @property
    def num_states(self) -> int:
        return self._counts.shape[0]

    @property
    def alphabet_size(self) -> int:
        return self._counts.shape[1]

    @property
    def counts(self) -> torch.Tensor:
        """long ``[Q, Σ]``: teacher samples per ``(ω, σ)`` (a copy)."""
        return self._counts.clone()

    @property
    def q_avg(self) -> torch.Tensor:
        """float32 ``[Q, Σ]``: mean teacher Q per ``(ω, σ)``, 0 where the count is 0."""
        safe = self._counts.clamp_min(1).to(torch.float64)
        return torch.where(self._counts > 0, self._sum / safe, 0.0).to(torch.float32)

    # ------------------------------------------------------------ accumulation
    def update(
        self,
        tensordict: TensorDictBase,
        values: torch.Tensor,
        *,
        automaton_state_key: NestedKey = "automaton_state",
        label_key: NestedKey = ("next", "label"),
        mask: torch.Tensor | None = None,
    ) -> None:
        """Add teacher samples: ``values`` (``[*B]`` or ``[*B, 1]``) are ``Q(s, ω, a_taken)``.

        ``tensordict`` (batch ``[*B]``) supplies ω (``automaton_state_key``, the state before the
        step) and σ (``label_key``). ``mask`` (bool ``[*B]``) drops padded samples.
        """
        if not isinstance(tensordict, TensorDictBase):
            raise TypeError(f"tensordict must be a TensorDictBase, got {type(tensordict).__name__}")
        batch_shape = tensordict.batch_size
        omega = _check_index(
            f"automaton_state ({automaton_state_key!r})",
            tensordict.get(automaton_state_key),
            self.num_states,
            batch_shape,
        )
        sigma = _check_index(f"label ({label_key!r})", tensordict.get(label_key), self.alphabet_size, batch_shape)
        if not isinstance(values, torch.Tensor):
            raise TypeError(f"values must be a tensor, got {type(values).__name__}")
        if not values.dtype.is_floating_point:
            raise TypeError(f"values must have a floating dtype, got {values.dtype}")
        if values.shape == batch_shape + (1,):
            values = values.squeeze(-1)
        if values.shape != batch_shape:
            raise ValueError(f"values must have shape {list(batch_shape)} (or [..., 1]), got {list(values.shape)}")
        values = values.detach().reshape(-1).to(torch.float64)
        if not bool(torch.isfinite(values).all()):
            raise ValueError("values must be finite (NaN/inf found)")
        if mask is not None:
            if mask.dtype != torch.bool:
                raise TypeError(f"mask must be bool, got {mask.dtype}")
            if mask.shape == batch_shape + (1,):
                mask = mask.squeeze(-1)
            if mask.shape != batch_shape:
                raise ValueError(f"mask must have shape {list(batch_shape)}, got {list(mask.shape)}")
            keep = mask.reshape(-1)
            omega, sigma, values = omega[keep], sigma[keep], values[keep]
        flat = (omega * self.alphabet_size + sigma).to(self._counts.device)
        self._sum.view(-1).index_add_(0, flat, values.to(self._sum.device))
        self._counts.view(-1).index_add_(0, flat, torch.ones_like(flat))

    @classmethod
    def from_experience(
        cls,
        tensordict: TensorDictBase,
        q_value_fn_or_module: TensorDictModuleBase | Callable[[TensorDictBase], torch.Tensor],
        num_states: int,
        alphabet_size: int,
        *,
        automaton_state_key: NestedKey = "automaton_state",
        label_key: NestedKey = ("next", "label"),
        action_key: NestedKey = "action",
        value_key: NestedKey | None = None,
        mask_key: NestedKey | None = None,
        chunk_size: int = 4096,
        alphabet: Sequence[str] | None = None,
    ) -> AutomatonQ:
        """Evaluate the teacher on ``tensordict`` (any batch shape) and average per ``(ω, σ)``.

        ``q_value_fn_or_module`` is either

        * a ``TensorDictModule`` (e.g. a ``QValueActor`` or a TD3/DDPG critic). It runs on a
          shallow copy of each chunk, so a ``QValueActor`` overwriting ``"action"`` with its
          greedy choice does not change which action is scored. With ``value_key=None`` the
          value is read from ``"action_value"`` ``[*B, A]`` at the *taken* action
          (``action_key``: index ``[*B]``/``[*B, 1]`` or one-hot ``[*B, A]``) or, if absent,
          from ``"state_action_value"`` ``[*B, 1]`` (a critic evaluated at the taken action).
          ``"chosen_action_value"`` is deliberately not used by default: it is the value of
          the greedy action, not of the action taken. An explicit ``value_key`` whose entry
          has the shape of ``"action_value"`` is gathered at the taken action, otherwise it is
          taken as already being ``Q(s, ω, a_taken)``;
        * a callable ``fn(chunk) -> Tensor [*b]`` returning ``Q(s, ω, a_taken)`` directly.

        The teacher runs under ``torch.no_grad()`` in chunks of ``chunk_size`` samples; the sums
        are accumulated with ``index_add_`` (no per-sample Python loop). ``mask_key`` names a
        bool entry that marks valid samples (e.g. ``("collector", "mask")``).
        """
        if not isinstance(tensordict, TensorDictBase):
            raise TypeError(f"tensordict must be a TensorDictBase, got {type(tensordict).__name__}")
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
            raise ValueError(f"chunk_size must be a positive int, got {chunk_size!r}")
        if not callable(q_value_fn_or_module):
            raise TypeError(
                "q_value_fn_or_module must be a TensorDictModule or a callable, "
                f"got {type(q_value_fn_or_module).__name__}"
            )
        table = cls.zeros(num_states, alphabet_size, alphabet=alphabet)
        flat = tensordict.reshape(-1)
        with torch.no_grad():
            for start in range(0, flat.shape[0], chunk_size):
                chunk = flat[start : start + chunk_size]
                values = cls._teacher_values(chunk, q_value_fn_or_module, action_key, value_key)
                mask = None if mask_key is None else chunk.get(mask_key)
                table.update(
                    chunk,
                    values,
                    automaton_state_key=automaton_state_key,
                    label_key=label_key,
                    mask=mask,
                )
        return table

    @staticmethod
    def _teacher_values(
        chunk: TensorDictBase,
        fn: TensorDictModuleBase | Callable[[TensorDictBase], torch.Tensor],
        action_key: NestedKey,
        value_key: NestedKey | None,
    ) -> torch.Tensor:
        if not isinstance(fn, TensorDictModuleBase):
            values = fn(chunk)
            if not isinstance(values, torch.Tensor):
                raise TypeError(f"the teacher callable must return a tensor, got {type(values).__name__}")
            return values
        taken = chunk.get(action_key)
        out = fn(chunk.copy())
        if value_key is None:
            keys = out.keys(include_nested=True)
            if "action_value" in keys:
                value_key = "action_value"
            elif "state_action_value" in keys:
                value_key = "state_action_value"
            else:
                raise ValueError(
                    "the teacher module wrote neither 'action_value' nor 'state_action_value'; "
                    "pass value_key"
                )
        value_key = unravel_key(value_key)
        values = out.get(value_key)
        if value_key != "action_value" and values.shape[:-1] == chunk.batch_size and values.shape[-1] == 1:
            return values
        if value_key == "action_value" or (values.ndim == chunk.batch_dims + 1 and values.shape[-1] > 1):
            return AutomatonQ._gather_taken(values, taken, chunk.batch_size, action_key)
        return values

    @staticmethod
    def _gather_taken(
        action_value: torch.Tensor, taken: torch.Tensor, batch_shape: torch.Size, action_key: NestedKey
    ) -> torch.Tensor:
        num_actions = action_value.shape[-1]
        if taken.shape == action_value.shape and num_actions > 1:
            index = taken.float().argmax(-1)
        elif taken.shape == batch_shape + (1,):
            index = taken.squeeze(-1)
        elif taken.shape == batch_shape:
            index = taken
        else:
            raise ValueError(
                f"action ({action_key!r}) must be an index {list(batch_shape)} / [..., 1] or one-hot "
                f"[..., {num_actions}], got {list(taken.shape)}"
            )
        if index.dtype.is_floating_point:
            raise TypeError(f"action ({action_key!r}) index must be an integer dtype, got {index.dtype}")
        return action_value.gather(-1, index.long().unsqueeze(-1)).squeeze(-1)

    # ---------------------------------------------------------------- I/O
    def state_dict(self) -> dict:
        """Plain tensors and strings only, so that ``torch.load(weights_only=True)`` reads it."""
        return {
            "format": _FORMAT,
            "version": _VERSION,
            "q_avg": self.q_avg,
            "counts": self.counts,
            "alphabet": list(self.alphabet) if self.alphabet is not None else None,
        }

    def save(self, path: str | os.PathLike) -> None:
        """Write the table to ``path`` (a torch file) atomically."""
        torch_save_atomic(self.state_dict(), path)

    @classmethod
    def load(cls, path: str | os.PathLike) -> AutomatonQ:
        """Read a table written by :meth:`save`; a corrupt or foreign file raises ``ValueError``."""
        return cls.from_state_dict(torch_load_safe(path, "AutomatonQ file"), source=os.fspath(path))

    @classmethod
    def from_state_dict(cls, data: object, *, source: str = "state dict") -> AutomatonQ:
        """Rebuild from :meth:`state_dict`'s output; a bad field raises ``ValueError`` naming it."""
        if not isinstance(data, dict) or data.get("format") != _FORMAT:
            raise ValueError(f"{source}: field 'format' must be {_FORMAT!r}")
        if data.get("version") != _VERSION:
            raise ValueError(f"{source}: field 'version' must be {_VERSION}, got {data.get('version')!r}")
        for field in ("q_avg", "counts"):
            if not isinstance(data.get(field), torch.Tensor):
                # ValueError, not TypeError: the file's content is bad, not the caller's argument.
                raise ValueError(f"{source}: field {field!r} must be a tensor")  # noqa: TRY004
        try:
            return cls(data["q_avg"], data["counts"], alphabet=data.get("alphabet"))
        except (TypeError, ValueError) as err:
            raise ValueError(f"{source}: {err}") from err

    # ------------------------------------------------------------- display
    def to_table(self, alphabet: Sequence[str] | None = None, *, precision: int = 3) -> str:
        """A text table: rows ω, columns σ (names from ``alphabet``), cells ``Q_avg (count)``.

        Pairs never seen print as ``—``.
        """
        names = self._check_alphabet(alphabet, self.alphabet_size) if alphabet is not None else self.alphabet
        if names is None:
            names = tuple(str(i) for i in range(self.alphabet_size))
        q_avg, counts = self.q_avg.tolist(), self._counts.tolist()
        cells = [
            [f"{q:.{precision}f} ({n})" if n > 0 else "—" for q, n in zip(q_row, n_row)]
            for q_row, n_row in zip(q_avg, counts)
        ]
        width = max([len(name) for name in names] + [len(c) for row in cells for c in row] + [3]) + 2
        lines = [
            "AutomatonQ: Q_avg (count) per automaton state ω (rows) and symbol σ (columns)",
            "ω \\ σ".ljust(5) + "".join(name.rjust(width) for name in names),
        ]
        for omega, row in enumerate(cells):
            lines.append(str(omega).ljust(5) + "".join(c.rjust(width) for c in row))
        return "\n".join(lines)

    def __str__(self) -> str:
        return self.to_table()

    def __repr__(self) -> str:
        return (f"AutomatonQ(num_states={self.num_states}, alphabet_size={self.alphabet_size}, "
                f"samples={int(self._counts.sum())})")
