"""One registry entry per algorithm: its config node, action space, agent builder, distillation
loss and how a student of it starts from the teacher.

Adding an algorithm is one module in :mod:`torchrl_automaton.trainers.algorithms` (which calls
:func:`register_algorithm`; every module there is imported with the package) and one yaml,
``conf/algo/<name>.yaml``, whose ``defaults`` name the node's Hydra schema
``<name>_schema``.

Example:
    >>> from torchrl_automaton.trainers import algorithm, registered_algorithms
    >>> registered_algorithms()
    ('qlearning', 'dqn', 'ddpg', 'td3')
    >>> spec = algorithm("td3")
    >>> spec.config.__name__, spec.discrete, spec.distillation_loss.__name__
    ('TD3Config', False, 'DistillationTD3Loss')
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from importlib import import_module
from typing import Any

from hydra.core.config_store import ConfigStore
from torchrl.objectives import LossModule

__all__ = ["Algorithm", "TeacherStart", "algorithm", "register_algorithm", "registered_algorithms"]

_ALGORITHMS: dict[str, Algorithm] = {}


@dataclass(frozen=True)
class TeacherStart:
    """What a student's start from the teacher may read: the teacher's table
    ``Q_T[ŝ, ω, a]`` and its ``AutomatonQ``, the surrogate's abstractions φ_s (and φ_a), and
    the dataset's student states as the env observes them with their abstract states."""

    table: Any
    automaton_q: Any
    state_abstraction: Any
    action_abstraction: Any = None
    observation: Any = None
    cells: Any = None
    seed: int = 0


@dataclass(frozen=True)
class Algorithm:
    """An algorithm as the pipeline and the loop use it.

    Attributes:
        name: the ``algo`` value.
        config: its config node, a :class:`~torchrl_automaton.trainers.TrainConfig` subclass
            (registered with Hydra as ``algo/<name>_schema``).
        discrete: whether it acts in a discrete action space.
        build: ``build(env, cfg, loss_cls, loss_kwargs) -> Agent``.
        distillation_loss: the loss class ``transfer=paper`` trains it with.
        lifted_start: ``lifted_start(agent, start: TeacherStart, env) -> figures``: the
            teacher's table through φ_s as the student's start (a table copied, a network
            fitted); the figures go into the run's summary.
        paper_start: ``paper_start(agent, start, env) -> figures``: the start of
            ``transfer=paper`` with ``distill_init`` (paper §4.3); ``None``: ``lifted_start``.
        needs_observations: whether ``lifted_start`` reads ``start.observation`` (a network
            fitted on the dataset's states) rather than the table alone.
    """

    name: str
    config: type
    discrete: bool
    build: Callable[..., Any]
    distillation_loss: type[LossModule]
    lifted_start: Callable[..., dict[str, dict[str, float]]]
    paper_start: Callable[..., dict[str, dict[str, float]]] | None = None
    needs_observations: bool = True

    def start_from_teacher(self, transfer: str, agent, start: TeacherStart, env) -> dict[str, dict[str, float]]:
        """The student's start for ``transfer`` (``"lifted"`` or ``"paper"``)."""
        fn = self.paper_start if transfer == "paper" and self.paper_start is not None else self.lifted_start
        return fn(agent, start, env)


def register_algorithm(spec: Algorithm) -> Algorithm:
    """Register ``spec`` under ``spec.name`` and its config node as Hydra's ``algo/<name>_schema``."""
    if not isinstance(spec, Algorithm):
        raise TypeError(f"register_algorithm takes an Algorithm, got {type(spec).__name__}")
    if spec.name in _ALGORITHMS and _ALGORITHMS[spec.name] != spec:
        raise ValueError(f"algorithm {spec.name!r} is already registered")
    _ALGORITHMS[spec.name] = spec
    ConfigStore.instance().store(group="algo", name=f"{spec.name}_schema", node=spec.config)
    return spec


def _load_builtins() -> None:
    import_module("torchrl_automaton.trainers.algorithms")


def registered_algorithms() -> tuple[str, ...]:
    """The registered algorithm names, in registration order."""
    _load_builtins()
    return tuple(_ALGORITHMS)


def algorithm(name: str, what: str = "algo") -> Algorithm:
    """The registered algorithm ``name``; ``ValueError`` naming ``what`` and the choices otherwise."""
    _load_builtins()
    if name not in _ALGORITHMS:
        raise ValueError(f"{what} must be one of {tuple(_ALGORITHMS)}, got {name!r}")
    return _ALGORITHMS[name]
