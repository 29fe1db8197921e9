"""Training checkpoints: everything :func:`~torchrl_automaton.trainers.train` needs to resume.

A checkpoint holds the loss module's ``state_dict`` (networks, target networks, the
distillation tables and η), every optimizer, the exploration module (ε / σ annealing), the
target updater's counter, the replay buffer, the frame and gradient-step counts, the evaluation
records so far and the torch RNG state, and the caller's ``identity`` of what the run was
trained from (a pipeline run: a hash of its configuration and the SHA-256 of its dataset, DFA
and teacher). It is written atomically (a kill while writing leaves the previous checkpoint
intact) and refuses to resume a run with a different configuration or identity.
"""

from __future__ import annotations

import hashlib
import os
from dataclasses import asdict, fields
from typing import Any, Protocol

import torch
from tensordict import TensorDict
from torchrl.data import TensorDictReplayBuffer

from torchrl_automaton._atomic import torch_bytes, torch_load_safe, write_atomic
from torchrl_automaton.trainers.builders import Agent
from torchrl_automaton.trainers.config import TrainConfig
from torchrl_automaton.trainers.registry import algorithm, registered_algorithms

__all__ = ["CheckpointLog", "load_checkpoint", "restore_checkpoint", "save_checkpoint"]

_FORMAT = "torchrl_automaton.train_checkpoint"
_VERSION = 1
# Fields that may differ between the killed run and its resumption without changing its numbers.
_FREE_FIELDS = ("progress",)


def _config_dict(cfg: TrainConfig) -> dict[str, Any]:
    data = asdict(cfg)
    if "hidden" in data:  # a tuple in the dataclass, a list once stored
        data["hidden"] = list(data["hidden"])
    for name in _FREE_FIELDS:
        data.pop(name)
    return data


class CheckpointLog(Protocol):
    """Told the SHA-256 of each checkpoint before the file is replaced and after (a run record
    that must name the file on disk whenever the process is killed)."""

    def writing(self, sha256: str) -> None: ...

    def written(self, sha256: str) -> None: ...


def save_checkpoint(path: str | os.PathLike, cfg: TrainConfig, agent: Agent, buffer: TensorDictReplayBuffer | None,
                    counters: dict[str, Any], identity: dict[str, str] | None = None,
                    log: CheckpointLog | None = None) -> None:
    """Write the resumable state of a run to ``path`` atomically.

    ``buffer`` is ``None`` for a run that keeps no experience (``train(keep_experience=False)``).

    ``counters`` holds the loop's own state (``frames``, ``grad_steps``, ``metrics``,
    ``last_eval``, ...); it is returned as is by :func:`restore_checkpoint`. ``identity``: what
    the run was trained from, which :func:`restore_checkpoint` compares. ``log``: told the file's
    SHA-256 before and after it is replaced.
    """
    updater = agent.target_updater
    state = {
        "format": _FORMAT,
        "version": _VERSION,
        "config": _config_dict(cfg),
        "loss": agent.loss.state_dict(),
        "optimizers": [opt.state_dict() for opt, _, _ in agent.optimizers],
        "exploration": agent.exploration.state_dict(),
        # the actor's start that algo.actor_anchor holds it near (taken at the first update)
        "actor_anchor": None if agent.anchor_params is None else dict(agent.anchor_params.flatten_keys(".").items()),
        "updater_counter": getattr(updater, "counter", None),
        "buffer": None if buffer is None else buffer.state_dict(),
        "counters": counters,
        "torch_rng": torch.get_rng_state(),
        "identity": identity,
    }
    data = torch_bytes(state)
    sha256 = hashlib.sha256(data).hexdigest()
    if log is not None:
        log.writing(sha256)
    write_atomic(path, data, "training checkpoint")
    if log is not None:
        log.written(sha256)


def load_checkpoint(path: str | os.PathLike) -> dict[str, Any]:
    """Read a checkpoint written by :func:`save_checkpoint` (raises ``ValueError`` if it is not one).

    Only tensors and plain containers are read (``torch.load(weights_only=True)``): a file
    holding any other pickled object is refused before it is built, so loading runs no code.
    """
    state = torch_load_safe(path, "training checkpoint")
    if not isinstance(state, dict) or state.get("format") != _FORMAT:
        raise ValueError(f"{os.fspath(path)!r} is not a torchrl_automaton training checkpoint")
    if state.get("version") != _VERSION:
        raise ValueError(f"checkpoint {os.fspath(path)!r} has version {state.get('version')!r}, "
                         f"this library reads version {_VERSION}")
    return state


def restore_checkpoint(state: dict[str, Any], cfg: TrainConfig, agent: Agent,
                       buffer: TensorDictReplayBuffer | None, identity: dict[str, str] | None = None) -> dict[str, Any]:
    """Load a checkpoint into a freshly built ``agent`` and ``buffer``; return its counters.

    Raises ``ValueError`` naming the fields if ``cfg`` differs from the checkpoint's
    configuration or ``identity`` (when given) from the one it was saved with (a resumed run
    must be the run that was interrupted), and if ``buffer`` is to be restored from a checkpoint
    that kept no experience (``buffer=None`` ignores a stored one).
    """
    current = _config_dict(cfg)
    # a checkpoint written before each algorithm had its own node holds every algorithm's fields
    every_algorithms = {f.name for name in registered_algorithms() for f in fields(algorithm(name).config)}
    saved = {k: v for k, v in state["config"].items() if k in current or k not in every_algorithms}
    changed = sorted(k for k in saved.keys() | current.keys() if saved.get(k) != current.get(k))
    if changed:
        detail = ", ".join(f"{k}: {saved.get(k)!r} → {current.get(k)!r}" for k in changed)
        raise ValueError(f"cannot resume: the configuration differs from the checkpoint's ({detail})")
    if identity is not None:
        saved = state.get("identity")
        if not isinstance(saved, dict):
            raise ValueError("cannot resume: the checkpoint does not record what it was trained from (written "
                             "before checkpoints recorded it); remove it to train the student afresh")
        changed = sorted(k for k in saved.keys() | identity.keys() if saved.get(k) != identity.get(k))
        if changed:
            detail = ", ".join(f"{k}: {saved.get(k)!r} → {identity.get(k)!r}" for k in changed)
            raise ValueError(f"cannot resume: the checkpoint was trained from another run's inputs ({detail}); "
                             "remove it to train the student afresh")
    if buffer is not None and state["buffer"] is None:  # refused before anything is loaded into the agent
        raise ValueError("cannot resume: the checkpoint kept no experience (keep_experience=False) and this run "
                         "keeps a replay buffer; resume it with keep_experience=False or start afresh")
    agent.loss.load_state_dict(state["loss"])
    for (opt, _, _), opt_state in zip(agent.optimizers, state["optimizers"], strict=True):
        opt.load_state_dict(opt_state)
    agent.exploration.load_state_dict(state["exploration"])
    if state.get("actor_anchor") is not None:  # absent from checkpoints written before the anchor existed
        agent.anchor_params = TensorDict(state["actor_anchor"]).unflatten_keys(".")
    if state["updater_counter"] is not None:
        agent.target_updater.counter = state["updater_counter"]
    if buffer is not None:
        buffer.load_state_dict(state["buffer"])
    torch.set_rng_state(state["torch_rng"])
    return state["counters"]
