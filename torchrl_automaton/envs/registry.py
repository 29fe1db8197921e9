"""``make_env``: the paper's benchmark envs by name."""

from __future__ import annotations

from typing import Callable, Sequence

import torch
from torchrl.envs import EnvBase

from torchrl_automaton.envs import blind_craftsman, building_bridge, continuous, dungeon_quest, officeworld
from torchrl_automaton.envs._roles import check_role

__all__ = ["ENV_NAMES", "GYM_NAMES", "make_env"]

_BUILDERS: dict[str, Callable[..., EnvBase]] = {
    "dungeon_quest": dungeon_quest.make,
    "dungeon_quest_continuous": continuous.make,
    "blind_craftsman": blind_craftsman.make,
    "officeworld": officeworld.make,
    "building_bridge": building_bridge.make,
}

#: valid ``name`` arguments of :func:`make_env`
ENV_NAMES: tuple[str, ...] = tuple(_BUILDERS)

#: gymnasium id stems: ``torchrl_automaton/<stem>-v0`` (student), ``<stem>Teacher-v0`` (teacher)
GYM_NAMES: dict[str, str] = {
    "dungeon_quest": "DungeonQuest",
    "dungeon_quest_continuous": "DungeonQuestContinuous",
    "blind_craftsman": "BlindCraftsman",
    "officeworld": "OfficeWorld",
    "building_bridge": "BuildingBridge",
}


def make_env(
    name: str,
    role: str = "student",
    batch_size: int | Sequence[int] = (1,),
    device: torch.device | str = "cpu",
    seed: int | None = None,
    **kwargs,
) -> EnvBase:
    """Build a batched benchmark env.

    Args:
        name: one of :data:`ENV_NAMES`.
        role: ``"student"`` (the paper's original env) or ``"teacher"`` (its simplified map).
        batch_size: the env's batch shape: an int, ``[N]``, ``()`` (one unbatched env) or any shape.
        device: where the TensorDicts and lookup tables live.
        seed: seeds the env's generator (used by ``random_start``); the dynamics are
            deterministic.
        **kwargs: ``time_limit`` (int; per-env default in each domain's ``TIME_LIMITS``),
            ``random_start`` (bool: reset to a uniformly drawn unlabelled cell/point), and for
            grid envs ``action_one_hot`` (bool: ``OneHot(4)`` actions instead of indices).

    Example:
        >>> from torchrl_automaton.envs import make_env
        >>> env = make_env("blind_craftsman", role="teacher", batch_size=8, seed=1)
        >>> env.batch_size, env.alphabet
        (torch.Size([8]), ('none', 'wood', 'factory', 'home'))
        >>> make_env("minecraft")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: unknown env name 'minecraft'; valid names: dungeon_quest, ..., building_bridge
    """
    if not isinstance(name, str):
        raise TypeError(f"env name must be a str, got {type(name).__name__}")
    if name not in _BUILDERS:
        raise ValueError(f"unknown env name {name!r}; valid names: {', '.join(ENV_NAMES)}")
    check_role(role)
    return _BUILDERS[name](role, batch_size=batch_size, device=device, seed=seed, **kwargs)
