"""What the transforms' ``set_keys`` share: checked renames of their tensordict entries, and
telling the env that holds a transform that its specs changed."""

from __future__ import annotations

from dataclasses import fields, replace
from typing import Any

from tensordict.utils import NestedKey, unravel_key
from torchrl.envs import Transform

__all__ = ["renamed_keys", "specs_changed"]


def renamed_keys(transform: Transform, renames: dict[str, NestedKey | None]) -> Any:
    """``transform.tensor_keys`` with ``renames`` applied: each name must be a field of the
    transform's ``_AcceptedKeys``, each key a str or a tuple of str, and ``None`` restores that
    field's default.

    Example:
        >>> from torchrl_automaton.automata import DFA
        >>> from torchrl_automaton.transforms import AutomatonTransform
        >>> t = AutomatonTransform(DFA.from_transitions(2, ("none", "a"), {(0, 1): 1}, accepting=[1]))
        >>> renamed_keys(t, {"label": ("agent", "symbol")}).label
        ('agent', 'symbol')
        >>> renamed_keys(t, {"lable": "x"})  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: 'lable' is not a key of AutomatonTransform; expected one of [...'label'...]
    """
    accepted = {f.name for f in fields(transform._AcceptedKeys)}
    updates = {}
    for name, value in renames.items():
        if name not in accepted:
            raise ValueError(f"{name!r} is not a key of {type(transform).__name__}; expected one of "
                             f"{sorted(accepted)}")
        if value is None:
            value = getattr(transform._AcceptedKeys(), name)
        str_tuple = isinstance(value, tuple) and all(isinstance(v, str) for v in value)
        if not (isinstance(value, str) or str_tuple):
            raise TypeError(f"key {name!r} must be a str or a tuple of str, got {value!r}")
        updates[name] = unravel_key(value)
    return replace(transform.tensor_keys, **updates)


def specs_changed(transform: Transform) -> None:
    """Have the env holding ``transform`` (if any) rebuild its specs on next access."""
    container = transform.__dict__.get("_container")
    if container is not None and container() is not None:
        container().empty_cache()
