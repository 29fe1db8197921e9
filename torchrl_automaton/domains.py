"""The static names of the five domains: env names, roles and gymnasium ids.

This module imports gymnasium but not torchrl, so that ``import torchrl_automaton`` can register
the gymnasium ids (gymnasium's ``"torchrl_automaton:torchrl_automaton/OfficeWorld-v0"`` imports
the package, then looks the id up) while ``import torchrl_automaton.automata`` stays free of
torchrl: a registration names its entry point as a string, imported only by ``gymnasium.make``.
"""

from __future__ import annotations

import gymnasium

ROLES = ("student", "teacher")

#: env name → gymnasium id stem: ``torchrl_automaton/<stem>-v0`` (student), ``<stem>Teacher-v0`` (teacher)
GYM_NAMES: dict[str, str] = {
    "dungeon_quest": "DungeonQuest",
    "dungeon_quest_continuous": "DungeonQuestContinuous",
    "blind_craftsman": "BlindCraftsman",
    "officeworld": "OfficeWorld",
    "building_bridge": "BuildingBridge",
}

#: the five benchmark domains, in registration order
ENV_NAMES: tuple[str, ...] = tuple(GYM_NAMES)

NAMESPACE = "torchrl_automaton"


def check_role(role: str) -> str:
    """Return ``role`` if it is ``"student"`` or ``"teacher"``, else raise."""
    if not isinstance(role, str):
        raise TypeError(f"role must be a str ('student' or 'teacher'), got {type(role).__name__}")
    if role not in ROLES:
        raise ValueError(f"role must be 'student' or 'teacher', got {role!r}")
    return role


def gym_id(name: str, role: str = "student") -> str:
    """Gymnasium id of an env, e.g. ``gym_id("officeworld", "teacher")``.

    Example:
        >>> from torchrl_automaton.envs.gym import gym_id
        >>> gym_id("officeworld"), gym_id("officeworld", "teacher")
        ('torchrl_automaton/OfficeWorld-v0', 'torchrl_automaton/OfficeWorldTeacher-v0')
        >>> gym_id("officeworld", "expert")
        Traceback (most recent call last):
        ...
        ValueError: role must be 'student' or 'teacher', got 'expert'
    """
    if name not in GYM_NAMES:
        raise ValueError(f"unknown env name {name!r}; valid names: {', '.join(ENV_NAMES)}")
    return f"{NAMESPACE}/{GYM_NAMES[name]}{'Teacher' if check_role(role) == 'teacher' else ''}-v0"


def register_gym_envs() -> list[str]:
    """Register every domain and role with gymnasium (idempotent); returns the ids.

    ``import torchrl_automaton`` calls it; the entry point ``AutomatonGymEnv`` (and so torchrl)
    is imported only when ``gymnasium.make`` builds one.

    Example:
        >>> from torchrl_automaton.envs.gym import register_gym_envs
        >>> "torchrl_automaton/BuildingBridgeTeacher-v0" in register_gym_envs()
        True
    """
    ids = []
    for name in ENV_NAMES:
        for role in ROLES:
            env_id = gym_id(name, role)
            if env_id not in gymnasium.registry:
                gymnasium.register(
                    id=env_id,
                    entry_point="torchrl_automaton.envs.gym:AutomatonGymEnv",
                    kwargs={"name": name, "role": role},
                )
            ids.append(env_id)
    return ids
