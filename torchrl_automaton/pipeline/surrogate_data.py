"""Where the surrogate teacher's data comes from: one config value, ``source``.

* ``"student_abstracted"`` (paper §4.2, §5): data from the student env, abstracted by φ. Grid
  envs are coarsened by ``factor`` (Dungeon Quest 10×10 → 5×5 with the default 2);
  continuous Dungeon Quest is discretized onto a ``grid_shape`` grid (default 5×5) with the
  four grid directions as prototype actions.
* ``"teacher_env"`` (paper Appendix A): data collected in the domain's small teacher map, used
  as it is (identity abstraction).

The surrogate's step is one step of the env the data came from, so its default time limit is
that env's.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import torch
from torchrl.data import Categorical, OneHot

from torchrl_automaton.data import DEFAULT_NUM_EPISODES, BehaviourConfig, OfflineDataset, collect_dataset
from torchrl_automaton.envs import ContinuousEnv, make_env
from torchrl_automaton.envs.grid import GridEnv
from torchrl_automaton.surrogate import (
    Abstraction,
    GridCoarsening,
    GridDiscretization,
    Identity,
    PrototypeActions,
    SurrogateEnv,
    TransitionModel,
)

__all__ = ["SOURCES", "build_surrogate", "default_abstractions", "source_role"]

#: valid ``source`` values
SOURCES = ("student_abstracted", "teacher_env")


def source_role(source: str) -> str:
    """The env role whose data a ``source`` uses (``"student"`` or ``"teacher"``).

    Example:
        >>> from torchrl_automaton.pipeline import source_role
        >>> source_role("student_abstracted"), source_role("teacher_env")
        ('student', 'teacher')
    """
    if source not in SOURCES:
        raise ValueError(f"source must be one of {SOURCES}, got {source!r}")
    return "student" if source == "student_abstracted" else "teacher"


def default_abstractions(
    env_name: str,
    source: str = "student_abstracted",
    *,
    factor: int | Sequence[int] = 2,
    grid_shape: Sequence[int] = (5, 5),
) -> tuple[Abstraction, Abstraction]:
    """``(φ_s, φ_a)`` for an env and source (see the module docstring).

    An env of another kind (a user's, registered with ``register_env``) gives its own with an
    ``abstractions()`` method returning ``(φ_s, φ_a)``; without one, a discrete ``position``
    and discrete actions are used as they are (``Identity``), and anything else raises
    ``ValueError``.

    Example:
        >>> from torchrl_automaton.pipeline import default_abstractions
        >>> default_abstractions("dungeon_quest")
        (GridCoarsening(grid_shape=[10, 10], factor=[2, 2]), Identity(size=4, grid_shape=None))
        >>> phi_s, phi_a = default_abstractions("dungeon_quest_continuous")
        >>> phi_s.grid_shape, phi_a.size
        ((5, 5), 4)
    """
    env = make_env(env_name, role=source_role(source), batch_size=[1])
    if isinstance(env, GridEnv):
        if source == "teacher_env":
            return Identity(env.num_cells, env.grid_shape), Identity(4)
        return GridCoarsening(env.grid_shape, factor), Identity(4)
    if isinstance(env, ContinuousEnv):
        extent = float(env.extent)
        return GridDiscretization(grid_shape, (0.0, 0.0), (extent, extent)), PrototypeActions.grid_directions()
    if callable(getattr(env, "abstractions", None)):
        return env.abstractions()
    position = env.observation_spec.get("position", None)
    action = env.action_spec
    discrete_position = isinstance(position, Categorical) and not isinstance(position, OneHot)
    if not discrete_position or not isinstance(action, (Categorical, OneHot)):
        raise ValueError(f"env {env_name!r} has no abstractions() method and its position ({type(position).__name__}) "
                         f"or action spec ({type(action).__name__}) is not discrete: give the env an abstractions() "
                         "returning (φ_s, φ_a)")
    num_actions = int(action.shape[-1]) if isinstance(action, OneHot) else int(action.space.n)
    grid = getattr(env, "grid_shape", None)
    return Identity(int(position.space.n), grid), Identity(num_actions)


def build_surrogate(
    env_name: str,
    source: str = "student_abstracted",
    *,
    dataset: OfflineDataset | str | os.PathLike | None = None,
    num_episodes: int | None = None,
    behaviour: BehaviourConfig | None = None,
    seed: int = 0,
    alpha: float = 0.0,
    support: str = "observed",
    factor: int | Sequence[int] = 2,
    grid_shape: Sequence[int] = (5, 5),
    time_limit: int | None = None,
    batch_size: int | Sequence[int] = (1,),
    device: torch.device | str = "cpu",
) -> SurrogateEnv:
    """The surrogate teacher env of ``env_name``, from ``source`` data.

    Args:
        env_name: a benchmark env name (:data:`~torchrl_automaton.envs.ENV_NAMES`).
        source: ``"student_abstracted"`` or ``"teacher_env"``.
        dataset: an :class:`~torchrl_automaton.data.OfflineDataset` or the path of a saved
            one, collected in the source's env (checked: role and env signature). If
            ``None``, ``num_episodes`` episodes are collected with ``behaviour`` and ``seed``.
        alpha, support: Laplace smoothing (see :class:`TransitionModel`).
        factor, grid_shape: the φ_s of ``student_abstracted`` (grid coarsening / plane
            discretization).
        time_limit: defaults to the data env's time limit.
        batch_size, device, seed: of the returned env (``seed`` also seeds the collection).

    The transition model is ``env.model`` (save it with ``env.model.save(path)``).

    Example:
        >>> from torchrl_automaton.pipeline import build_surrogate
        >>> env = build_surrogate("dungeon_quest", "student_abstracted", num_episodes=100, batch_size=[4])
        >>> env.grid_shape, env.time_limit, env.model.info["dataset"]["role"]
        ((5, 5), 150, 'student')
        >>> build_surrogate("dungeon_quest", "teacher_env", num_episodes=50).grid_shape
        (5, 5)
    """
    role = source_role(source)
    if dataset is None:
        dataset = collect_dataset(env_name, role, DEFAULT_NUM_EPISODES if num_episodes is None else num_episodes,
                                  behaviour=behaviour, seed=seed)
    elif isinstance(dataset, (str, os.PathLike, Path)):
        dataset = OfflineDataset.load(dataset)
    elif not isinstance(dataset, OfflineDataset):
        raise TypeError(f"dataset must be an OfflineDataset, a path or None, got {type(dataset).__name__}")
    if dataset.meta.get("role") not in (None, role):
        raise ValueError(f"source={source!r} needs data from the {role} env, but the dataset was collected in the "
                         f"{dataset.meta.get('role')} env")
    dataset.check_env(make_env(env_name, role=role, batch_size=[1]))
    phi_s, phi_a = default_abstractions(env_name, source, factor=factor, grid_shape=grid_shape)
    model = TransitionModel.from_dataset(dataset, phi_s, phi_a, alpha=alpha, support=support,
                                         info={"source": source, "env": env_name})
    if time_limit is None:
        time_limit = dataset.meta.get("time_limit")
        if time_limit is None:
            raise ValueError("the dataset records no time_limit; pass time_limit")
    return SurrogateEnv(model, time_limit=int(time_limit), batch_size=batch_size, device=device, seed=seed,
                        name=f"surrogate/{env_name}/{source}")
