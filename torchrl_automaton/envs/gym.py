"""Gymnasium registration: every benchmark env as a single-agent ``gymnasium.Env``.

Ids are ``torchrl_automaton/<Name>-v0`` and ``torchrl_automaton/<Name>Teacher-v0`` with
``<Name>`` in :data:`~torchrl_automaton.envs.registry.GYM_NAMES`; they are registered when
:mod:`torchrl_automaton.envs` is imported. The step runs the same ``transition`` code (and
lookup tables) as the batched env, on one agent.

Observation: the batched env's ``observation`` vector (float32). Action: ``Discrete(4)`` for
grids, ``Box(-1, 1, (2,))`` for the continuous env. ``info`` holds ``label`` (``np.int64``),
``position`` (``np.int64`` cell, or float32 ``(x, y)``), ``success`` (``np.bool_``), ``task_state``
(``np.int64``) and ``task_flags`` (bool array). Time limits are enforced inside (``truncated``),
so the registrations have no extra ``TimeLimit`` wrapper.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from tensordict import TensorDict

from torchrl_automaton.envs.continuous import EXTENT, ContinuousEnv
from torchrl_automaton.envs.registry import ENV_NAMES, GYM_NAMES, make_env

__all__ = ["AutomatonGymEnv", "gym_id", "register_gym_envs"]

NAMESPACE = "torchrl_automaton"


def gym_id(name: str, role: str = "student") -> str:
    """Gymnasium id of an env, e.g. ``gym_id("officeworld", "teacher")``.

    Example:
        >>> from torchrl_automaton.envs.gym import gym_id
        >>> gym_id("officeworld"), gym_id("officeworld", "teacher")
        ('torchrl_automaton/OfficeWorld-v0', 'torchrl_automaton/OfficeWorldTeacher-v0')
    """
    if name not in GYM_NAMES:
        raise ValueError(f"unknown env name {name!r}; valid names: {', '.join(ENV_NAMES)}")
    return f"{NAMESPACE}/{GYM_NAMES[name]}{'Teacher' if role == 'teacher' else ''}-v0"


class AutomatonGymEnv(gymnasium.Env):
    """One agent of a benchmark env behind the gymnasium API.

    Args:
        name, role: as in :func:`~torchrl_automaton.envs.make_env`.
        render_mode: ``"rgb_array"`` or ``"ansi"`` (text), or ``None``.
        **kwargs: ``time_limit``, ``random_start`` (drawn from ``reset(seed=...)``'s RNG).

    Example:
        >>> import gymnasium
        >>> from torchrl_automaton.envs.officeworld import xy_to_cell  # importing registers the ids
        >>> env = gymnasium.make("torchrl_automaton/OfficeWorld-v0")
        >>> obs, info = env.reset(seed=0)
        >>> obs.shape, obs.dtype, type(info["label"])
        ((21,), dtype('float32'), <class 'numpy.int64'>)
        >>> obs, reward, terminated, truncated, info = env.step(3)  # right, through the door
        >>> int(info["position"]) == xy_to_cell(3, 1), reward, terminated
        (True, 0.0, False)
    """

    metadata = {"render_modes": ["rgb_array", "ansi"], "render_fps": 8}

    def __init__(self, name: str, role: str = "student", render_mode: str | None = None, **kwargs: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.random_start = bool(kwargs.pop("random_start", False))
        # the batched env (batch 1) is built only for its dynamics, task automaton and drawing
        self.batched = make_env(name, role=role, batch_size=[1], **kwargs)
        self.dynamics = self.batched.dynamics
        self.render_mode = render_mode
        self.continuous = isinstance(self.batched, ContinuousEnv)
        if self.continuous:
            self.observation_space = spaces.Box(0.0, 1.0, shape=(2,), dtype=np.float32)
            self.action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        else:
            dim = self.dynamics.obs_table.shape[1]
            self.observation_space = spaces.Box(0.0, 1.0, shape=(dim,), dtype=np.float32)
            self.action_space = spaces.Discrete(4)
        self._state: tuple[torch.Tensor, torch.Tensor, torch.Tensor] | None = None

    @property
    def alphabet(self) -> tuple[str, ...]:
        """Event names; index 0 is ``"none"``."""
        return self.batched.alphabet

    def task_dfa(self):
        """The ground-truth task automaton (see the batched env)."""
        return self.batched.task_dfa()

    def optimal_episode_length(self) -> int:
        """Fewest steps of a successful episode from the start."""
        return self.batched.optimal_episode_length()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        dyn = self.dynamics
        if self.continuous:
            position = dyn.start.clone().view(1, 2)
            while self.random_start:
                position = torch.as_tensor(self.np_random.uniform(0.0, EXTENT, size=(1, 2)), dtype=torch.float32)
                if not bool(dyn.inside(position).any()):
                    break
        elif self.random_start:
            position = dyn.start_cells[int(self.np_random.integers(len(dyn.start_cells)))].view(1)
        else:
            position = dyn.start.view(1)
        zero = torch.zeros(1, dtype=torch.long)
        self._state = (position, zero, zero)
        return self._observe(position), self._info(position, zero, zero, torch.zeros(1, dtype=torch.bool))

    def step(self, action):
        if self._state is None:
            raise RuntimeError("call reset() before step()")
        if not self.action_space.contains(np.asarray(action, dtype=self.action_space.dtype)
                                          if self.continuous else action):
            raise ValueError(f"action {action!r} is not in the action space {self.action_space}")
        if self.continuous:
            act = torch.as_tensor(np.asarray(action, dtype=np.float32)).view(1, 2)
        else:
            act = torch.tensor([int(action)])
        out = self.dynamics.transition(*self._state, act)
        self._state = (out.position, out.task_state, out.elapsed)
        terminated, truncated = bool(out.terminated), bool(out.truncated)
        if terminated or truncated:
            self._state = None  # gymnasium semantics: reset() before the next step
        reward = 1.0 if bool(out.success) else 0.0
        info = self._info(out.position, out.label, out.task_state, out.success)
        return self._observe(out.position), reward, terminated, truncated, info

    def render(self):
        if self.render_mode is None:
            return None
        pos = self._last_position
        td = None if pos is None else TensorDict({"position": pos}, batch_size=[1])
        return self.batched.render(td, mode="text" if self.render_mode == "ansi" else "rgb_array")

    _last_position: torch.Tensor | None = None

    def _observe(self, position: torch.Tensor) -> np.ndarray:
        self._last_position = position
        if self.continuous:
            return (position / EXTENT).view(2).numpy().astype(np.float32)
        return self.dynamics.observe(position).view(-1).numpy().copy()

    def _info(self, position, label, task_state, success) -> dict[str, Any]:
        pos = position.view(2).numpy().copy() if self.continuous else np.int64(position.item())
        return {
            "label": np.int64(label.item()),
            "position": pos,
            "success": np.bool_(success.item()),
            "task_state": np.int64(task_state.item()),
            "task_flags": self.dynamics.flags_of(task_state).view(-1).numpy().copy(),
        }


def register_gym_envs() -> list[str]:
    """Register every env and role with gymnasium (idempotent); returns the ids.

    Example:
        >>> from torchrl_automaton.envs.gym import register_gym_envs
        >>> "torchrl_automaton/BuildingBridgeTeacher-v0" in register_gym_envs()
        True
    """
    ids = []
    for name in ENV_NAMES:
        for role in ("student", "teacher"):
            env_id = gym_id(name, role)
            if env_id not in gymnasium.registry:
                gymnasium.register(
                    id=env_id,
                    entry_point="torchrl_automaton.envs.gym:AutomatonGymEnv",
                    kwargs={"name": name, "role": role},
                )
            ids.append(env_id)
    return ids
