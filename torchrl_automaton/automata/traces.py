"""From trajectories to RPNI samples (DESIGN.md, "Traces").

A trajectory's label sequence drops symbol 0 ("nothing happened"); every proper prefix is
``NEUTRAL`` and the whole sequence is ``ACCEPT`` after a success, ``DEAD`` after a failure and
``NEUTRAL`` after a time-out.
"""

from __future__ import annotations

from enum import IntEnum

import torch

from torchrl_automaton.automata.dfa import Output
from torchrl_automaton.automata.rpni import PrefixTree

__all__ = ["EpisodeEnd", "episode_traces"]


class EpisodeEnd(IntEnum):
    """How an episode ended."""

    TIMEOUT = 0
    SUCCESS = 1
    FAILURE = 2


_END_OUTPUT = {EpisodeEnd.TIMEOUT: Output.NEUTRAL, EpisodeEnd.SUCCESS: Output.ACCEPT,
               EpisodeEnd.FAILURE: Output.DEAD}


def _collapse(seq: list[int]) -> tuple[list[int], list[int]]:
    """Repeat-free sequence and, per raw prefix length, the collapsed prefix length."""
    kept: list[int] = []
    position = [0]
    for symbol in seq:
        if not kept or kept[-1] != symbol:
            kept.append(symbol)
        position.append(len(kept))
    return kept, position


def episode_traces(
    labels: torch.Tensor,
    lengths: torch.Tensor,
    ends: torch.Tensor,
    collapse_repeats: bool = False,
) -> list[tuple[list[int], list[int]]]:
    """RPNI samples ``(sequence, per-prefix outputs)``, one per episode.

    Args:
        labels: long ``[N, T]``, the label of every step (padding past ``lengths`` is ignored).
        lengths: long ``[N]``, the number of steps of each episode (``0..T``).
        ends: long ``[N]`` of :class:`EpisodeEnd`.
        collapse_repeats: merge runs of one symbol (``a a b`` → ``a b``). Only valid when
            repeating an event never matters; if the data shows that it does (two raw prefixes
            that collapse alike but carry different outputs) a ``ValueError`` says so.

    Example:
        >>> import torch
        >>> from torchrl_automaton.automata import EpisodeEnd, episode_traces
        >>> labels = torch.tensor([[0, 1, 0, 2], [2, 0, 0, 0]])
        >>> episode_traces(labels, torch.tensor([4, 1]),
        ...                torch.tensor([EpisodeEnd.SUCCESS, EpisodeEnd.FAILURE]))
        [([1, 2], [0, 0, 1]), ([2], [0, 2])]
    """
    for name, tensor, ndim in (("labels", labels, 2), ("lengths", lengths, 1), ("ends", ends, 1)):
        if not isinstance(tensor, torch.Tensor):
            raise TypeError(f"{name} must be a torch.Tensor, got {type(tensor).__name__}")
        if tensor.is_floating_point() or tensor.dtype == torch.bool:
            raise TypeError(f"{name} must be an integer tensor, got {tensor.dtype}")
        if tensor.ndim != ndim:
            raise ValueError(f"{name} must have {ndim} dimension(s), got shape {tuple(tensor.shape)}")
    num, horizon = labels.shape
    if lengths.shape[0] != num or ends.shape[0] != num:
        raise ValueError(f"lengths and ends need one entry per episode ({num}), got "
                         f"{lengths.shape[0]} and {ends.shape[0]}")
    if num and (lengths.min() < 0 or lengths.max() > horizon):
        raise ValueError(f"lengths must lie in [0, {horizon}], got {int(lengths.min())}..{int(lengths.max())}")
    if num and (ends.min() < 0 or ends.max() > max(EpisodeEnd)):
        raise ValueError(f"ends must be EpisodeEnd values 0..{int(max(EpisodeEnd))}, got {ends.unique().tolist()}")
    if labels.numel() and labels.min() < 0:
        raise ValueError(f"labels must be non-negative symbols, got {int(labels.min())}")
    steps = torch.arange(horizon).expand(num, horizon) < lengths.unsqueeze(1)
    events = steps & (labels != 0)
    rows = labels.tolist()
    masks = events.tolist()
    finals = [int(_END_OUTPUT[EpisodeEnd(e)]) for e in ends.tolist()]
    samples = []
    for row, mask, final in zip(rows, masks, finals):
        seq = [symbol for symbol, keep in zip(row, mask) if keep]
        samples.append((seq, [int(Output.NEUTRAL)] * len(seq) + [final]))
    if not collapse_repeats:
        return samples
    collapsed = []
    for index, (seq, outputs) in enumerate(samples):
        kept, position = _collapse(seq)
        merged = [None] * (len(kept) + 1)
        for raw_length, out in enumerate(outputs):
            at = position[raw_length]
            if merged[at] is None:
                merged[at] = out
            elif merged[at] != out:
                raise ValueError(
                    f"collapse_repeats is refuted by episode {index}: prefixes {seq[:raw_length]} and a shorter "
                    f"one collapse to {kept[:at]} but are labelled {Output(out).name} and {Output(merged[at]).name}")
        collapsed.append((kept, merged))
    try:
        PrefixTree(collapsed, alphabet_size=max(1, int(labels.max()) + 1) if labels.numel() else 1)
    except ValueError as err:
        PrefixTree(samples)  # raw data conflicts are the data's fault, not collapsing's
        raise ValueError(f"collapse_repeats is refuted by the data: {err}") from err
    return collapsed
