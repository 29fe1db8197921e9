"""One registry entry per algorithm: its config node, action space, agent builder, distillation
loss and how a student of it starts from the teacher.

Adding an algorithm is one module in :mod:`torchrl_automaton.trainers.algorithms` (which calls
:func:`register_algorithm`; every module there is imported with the package) and one yaml,
``conf/algo/<name>.yaml``, whose ``defaults`` name the node's Hydra schema ``<name>_schema``
(registered by :mod:`torchrl_automaton.pipeline.config` for every registered algorithm).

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

from torchrl.objectives import LossModule

__all__ = ["Algorithm", "TeacherStart", "algorithm", "register_algorithm", "registered_algorithms"]

_ALGORITHMS: dict[str, Algorithm] = {}


@dataclass(frozen=True)
class TeacherStart:
    """What a student's start from the teacher may read: the teacher's table
    ``Q_T[ŝ, ω, a]`` and its ``AutomatonQ``, the surrogate's abstractions φ_s (and φ_a), and, for
    a network student, the dataset's student states as the env observes them
    (``observation``) with their abstract states (``cells``); ``actor_start``: how an
    actor-critic student's actor begins (``ActorCriticConfig.actor_start``); ``prior_steps``: the
    steps fitting a DQN network to the table (``DQNConfig.prior_steps``)."""

    table: Any
    automaton_q: Any
    state_abstraction: Any
    action_abstraction: Any = None
    observation: Any = None
    cells: Any = None
    seed: int = 0
    actor_start: str = "ascent"
    prior_steps: int = 20_000


@dataclass(frozen=True)
class Algorithm:
    """An algorithm as the pipeline and the loop use it.

    Attributes:
        name: the ``algo`` value.
        config: its config node, a :class:`~torchrl_automaton.trainers.TrainConfig` subclass
            (Hydra's ``algo/<name>_schema``).
        discrete: whether it acts in a discrete action space.
        tabular: whether its agent is a table over discrete inputs (``position``, ω) rather than
            a network over ``observation`` (⊕ the one-hot ω).
        build: ``build(env, cfg, in_keys, observation_spec, action_spec, loss_cls, loss_kwargs)
            -> Agent``, after :func:`~torchrl_automaton.trainers.build_agent` checked the keys and
            the action space.
        distillation_loss: the loss class ``transfer=paper`` trains it with.
        lifted_start: ``lifted_start(agent, start: TeacherStart, env) -> figures``: the
            teacher's table through φ_s as the student's start (a table copied, a network
            fitted); the figures go into the run's summary.
        paper_start: ``paper_start(agent, start, env) -> figures``: the start of
            ``transfer=paper`` with ``distill_init`` (paper §4.3) where it is not the lifted one
            (the table's ``Q_avg`` init, which needs no φ_s); ``None``: ``lifted_start``.
    """

    name: str
    config: type
    discrete: bool
    tabular: bool
    build: Callable[..., Any]
    distillation_loss: type[LossModule]
    lifted_start: Callable[..., dict[str, dict[str, float]]]
    paper_start: Callable[..., dict[str, dict[str, float]]] | None = None

    def start_reads_phi(self, transfer: str) -> bool:
        """Whether the start of ``transfer`` lifts the teacher's table through φ_s (so it needs a
        surrogate over the student's own states, ``student_abstracted``)."""
        return not (transfer == "paper" and self.paper_start is not None)

    def start_from_teacher(self, transfer: str, agent, start: TeacherStart, env) -> dict[str, dict[str, float]]:
        """Start ``agent`` from the teacher for ``transfer`` (``"lifted"`` or ``"paper"``); returns
        the figures of the fit (a network prior's MSE) for the run's summary."""
        fn = self.lifted_start if self.start_reads_phi(transfer) else self.paper_start
        return fn(agent, start, env)


def register_algorithm(spec: Algorithm) -> Algorithm:
    """Register ``spec`` under ``spec.name``."""
    if not isinstance(spec, Algorithm):
        raise TypeError(f"register_algorithm takes an Algorithm, got {type(spec).__name__}")
    if spec.name in _ALGORITHMS and _ALGORITHMS[spec.name] != spec:
        raise ValueError(f"algorithm {spec.name!r} is already registered")
    _ALGORITHMS[spec.name] = spec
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
