"""The env registry: ``register_env(name, factory)``, ``make_env(name, ...)``, and the five domains.

A *factory* is ``factory(role, batch_size, seed) -> EnvBase`` (keyword arguments ``batch_size``
and ``seed``, plus whichever of ``device``, ``time_limit``, ``random_start``… the caller of
:func:`make_env` passes); it returns an env that satisfies the env protocol
(:class:`~torchrl_automaton.labelled_env.LabelledEnv`, checked on every build). The five
benchmark domains register through :func:`register_env` like any user env; an env yaml names a
user's factory by dotted path (``factory: my_package.envs:make_corridor``, see
:func:`load_factory` and ``docs/envs.md``).
"""

from __future__ import annotations

import importlib
import inspect
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import torch
from torchrl.envs import EnvBase

from torchrl_automaton.domains import ENV_NAMES, GYM_NAMES, ROLES, check_role
from torchrl_automaton.envs import blind_craftsman, building_bridge, continuous, dungeon_quest, officeworld
from torchrl_automaton.labelled_env import check_env_protocol

__all__ = ["ENV_NAMES", "GYM_NAMES", "env_factory", "env_roles", "load_factory", "make_env", "register_env",
           "registered_envs"]

EnvFactory = Callable[..., EnvBase]


@dataclass(frozen=True)
class _Entry:
    factory: EnvFactory
    roles: tuple[str, ...]


_REGISTRY: dict[str, _Entry] = {}


def register_env(name: str, factory: EnvFactory, *, roles: Sequence[str] = ("student",)) -> None:
    """Make ``make_env(name, ...)`` (and so ``collect_dataset``, ``build_surrogate`` and
    ``train.py``'s ``env.name``) build envs with ``factory``.

    Args:
        name: the env's name (``env.name`` in a config).
        factory: ``factory(role, batch_size, seed, **kwargs) -> EnvBase``; see the module docstring.
        roles: the roles ``factory`` builds: ``("student",)``, or ``("student", "teacher")`` when it
            also builds a small teacher map (what ``env.surrogate_source=teacher_env`` collects in).

    Registering the same factory with the same roles again does nothing (a config validated twice
    registers twice); another factory or other roles under a taken name raise ``ValueError``.

    Example:
        >>> from torchrl_automaton.envs import dungeon_quest, make_env, register_env
        >>> register_env("my_dungeon", dungeon_quest.make, roles=("student", "teacher"))
        >>> register_env("my_dungeon", dungeon_quest.make, roles=("student", "teacher"))  # again: nothing happens
        >>> make_env("my_dungeon", "teacher", batch_size=[2], seed=0).grid_shape
        (5, 5)
        >>> register_env("officeworld", dungeon_quest.make)
        Traceback (most recent call last):
        ...
        ValueError: env name 'officeworld' is already registered (to officeworld.make); choose another name
    """
    if not isinstance(name, str) or not name:
        raise TypeError(f"env name must be a non-empty str, got {name!r}")
    if not callable(factory):
        raise TypeError(f"the factory of env {name!r} must be callable (role, batch_size, seed) -> EnvBase, "
                        f"got {type(factory).__name__}")
    if isinstance(roles, str) or not isinstance(roles, Sequence):
        raise TypeError(f"roles must be a sequence of role names, got {roles!r}")
    roles = tuple(check_role(role) for role in roles)
    if "student" not in roles or len(set(roles)) != len(roles):
        raise ValueError(f"roles must name 'student' (and optionally 'teacher') once each, got {list(roles)}")
    entry = _Entry(factory, roles)
    known = _REGISTRY.get(name)
    if known is not None and known != entry:
        raise ValueError(f"env name {name!r} is already registered (to {_describe(known.factory)}); choose another "
                         "name")
    _REGISTRY[name] = entry


def registered_envs() -> tuple[str, ...]:
    """Every name :func:`make_env` accepts, the five domains first (in registration order).

    Example:
        >>> from torchrl_automaton.envs import ENV_NAMES, registered_envs
        >>> registered_envs()[:len(ENV_NAMES)] == ENV_NAMES
        True
    """
    return tuple(_REGISTRY)


def env_roles(name: str) -> tuple[str, ...]:
    """The roles the factory of a registered env builds (``("student",)`` or both).

    Example:
        >>> from torchrl_automaton.envs.registry import env_roles
        >>> env_roles("officeworld")
        ('student', 'teacher')
    """
    return _entry(name).roles


def env_factory(name: str) -> EnvFactory:
    """The factory registered under ``name``.

    Example:
        >>> from torchrl_automaton.envs.registry import env_factory
        >>> env_factory("officeworld").__module__
        'torchrl_automaton.envs.officeworld'
    """
    return _entry(name).factory


def load_factory(path: str) -> EnvFactory:
    """The callable a dotted path names: ``"package.module:function"`` (or ``"package.module.function"``).

    The module is imported (it must be installed or on ``PYTHONPATH``); a path that does not
    import, or names something that is not callable, raises ``ValueError``.

    Example:
        >>> from torchrl_automaton.envs import load_factory
        >>> load_factory("torchrl_automaton.envs.officeworld:make").__name__
        'make'
        >>> load_factory("torchrl_automaton.envs.grid:ACTIONS")
        Traceback (most recent call last):
        ...
        ValueError: 'torchrl_automaton.envs.grid:ACTIONS' names an object of type tuple, not a callable factory
    """
    if not isinstance(path, str):
        raise TypeError(f"a factory path must be a str 'package.module:function', got {type(path).__name__}")
    module_name, sep, attr = path.partition(":") if ":" in path else path.rpartition(".")
    if not sep or not module_name or not attr:
        raise ValueError(f"{path!r} is not a dotted path 'package.module:function'")
    try:
        module = importlib.import_module(module_name)
    except ImportError as err:
        raise ValueError(f"cannot import {module_name!r} for the factory {path!r} ({err}); is it installed or on "
                         "PYTHONPATH?") from err
    factory = module
    for part in attr.split("."):
        if not hasattr(factory, part):
            raise ValueError(f"module {module_name!r} has no {attr!r} (the factory {path!r})")
        factory = getattr(factory, part)
    if not callable(factory):
        raise ValueError(f"{path!r} names an object of type {type(factory).__name__}, not a callable factory")
    return factory


def make_env(
    name: str,
    role: str = "student",
    batch_size: int | Sequence[int] = (1,),
    device: torch.device | str | None = None,
    seed: int | None = None,
    **kwargs,
) -> EnvBase:
    """Build a batched env by its registered name.

    Args:
        name: one of :func:`registered_envs` (:data:`ENV_NAMES` and what :func:`register_env` added).
        role: ``"student"`` (the paper's original env) or ``"teacher"`` (its simplified map).
        batch_size: the env's batch shape: an int, ``[N]``, ``()`` (one unbatched env) or any shape.
        device: where the TensorDicts and lookup tables live (passed on only when given; the
            domains default to the CPU).
        seed: seeds the env's generator (used by ``random_start``); the dynamics are
            deterministic.
        **kwargs: passed to the factory. The domains take ``time_limit`` (int; per-env default in
            each domain's ``TIME_LIMITS``), ``random_start`` (bool: reset to a uniformly drawn
            unlabelled cell/point), and for grid envs ``action_one_hot`` (bool: ``OneHot(4)``
            actions instead of indices).

    Example:
        >>> from torchrl_automaton.envs import make_env
        >>> env = make_env("blind_craftsman", role="teacher", batch_size=8, seed=1)
        >>> env.batch_size, env.alphabet
        (torch.Size([8]), ('none', 'wood', 'factory', 'home'))
        >>> make_env("minecraft")  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        ValueError: unknown env name 'minecraft'; valid names: dungeon_quest, ..., building_bridge...
    """
    entry = _entry(name)
    if check_role(role) not in entry.roles:
        raise ValueError(f"env {name!r} has no {role} map (its factory builds {list(entry.roles)}); with "
                         "env.surrogate_source, use student_abstracted")
    options = {"batch_size": batch_size, "seed": seed, **({} if device is None else {"device": device}), **kwargs}
    try:
        inspect.signature(entry.factory).bind(role, **options)
    except TypeError as err:
        raise TypeError(f"the factory of env {name!r} ({_describe(entry.factory)}) cannot take role and "
                        f"{sorted(options)}: {err}") from err
    except ValueError:  # no signature to inspect (a builtin): let the call itself decide
        pass
    try:
        env = entry.factory(role, **options)
    except Exception as err:  # the factory may be a user's: say whose call failed, keep its error as the cause
        kind = TypeError if isinstance(err, TypeError) else ValueError if isinstance(err, ValueError) else RuntimeError
        raise kind(f"the factory of env {name!r} ({_describe(entry.factory)}) failed to build its {role} env: "
                   f"{type(err).__name__}: {err}") from err
    if not isinstance(env, EnvBase):
        raise TypeError(f"the factory of env {name!r} returned a {type(env).__name__}, not a torchrl EnvBase")
    asked = torch.Size([batch_size] if isinstance(batch_size, int) else batch_size)
    if env.batch_size != asked:
        raise ValueError(f"the factory of env {name!r} ({_describe(entry.factory)}) was asked for batch_size "
                         f"{list(asked)} and returned an env of batch size {list(env.batch_size)}: a factory must "
                         "build the batch it is given")
    return check_env_protocol(env)


def _entry(name: str) -> _Entry:
    if not isinstance(name, str):
        raise TypeError(f"env name must be a str, got {type(name).__name__}")
    if name not in _REGISTRY:
        raise ValueError(f"unknown env name {name!r}; valid names: {', '.join(_REGISTRY)} (register_env adds "
                         "one; an env yaml names its factory with 'factory:')")
    return _REGISTRY[name]


def _describe(factory: EnvFactory) -> str:
    module = getattr(factory, "__module__", "") or ""
    return f"{module.rpartition('.')[2]}.{getattr(factory, '__qualname__', type(factory).__name__)}"


_DOMAINS = {"dungeon_quest": dungeon_quest.make, "dungeon_quest_continuous": continuous.make,
            "blind_craftsman": blind_craftsman.make, "officeworld": officeworld.make,
            "building_bridge": building_bridge.make}
# ENV_NAMES (the five domains, in this order) and GYM_NAMES live in torchrl_automaton.domains, which
# `import torchrl_automaton` reads to register the gymnasium ids without importing torchrl.
for _name in ENV_NAMES:
    register_env(_name, _DOMAINS[_name], roles=ROLES)
