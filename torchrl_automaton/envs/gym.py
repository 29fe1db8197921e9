"""Gymnasium both ways: every benchmark env as a ``gymnasium.Env``, and any gymnasium env as a
labelled env (:func:`gym_labelled_env`: TorchRL's ``GymEnv`` + ``LabelingTransform`` + user
functions for ``position`` and ``success``).

Ids are ``torchrl_automaton/<Name>-v0`` and ``torchrl_automaton/<Name>Teacher-v0`` with
``<Name>`` in :data:`~torchrl_automaton.envs.registry.GYM_NAMES`; ``import torchrl_automaton``
registers them (:func:`register_gym_envs`, which imports no torchrl), so
``gymnasium.make("torchrl_automaton:torchrl_automaton/OfficeWorld-v0")`` works from a bare
interpreter. The step runs the same ``transition`` code (and
lookup tables) as the batched env, on one agent.

Observation: the batched env's ``observation`` vector (float32). Action: ``Discrete(4)`` for
grids, ``Box(-1, 1, (2,))`` for the continuous env. ``info`` holds ``label`` (``np.int64``),
``position`` (``np.int64`` cell, or float32 ``(x, y)``), ``success`` (``np.bool_``), ``task_state``
(``np.int64``) and ``task_flags`` (bool array). Time limits are enforced inside (``truncated``),
so the registrations have no extra ``TimeLimit`` wrapper.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey, unravel_key
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import Compose, DTypeCastTransform, GymEnv, GymWrapper, SerialEnv, TransformedEnv
from torchrl.envs.gym_like import default_info_dict_reader
from torchrl.envs.transforms import Transform

from torchrl_automaton.automata import DFA
from torchrl_automaton.domains import gym_id, register_gym_envs
from torchrl_automaton.envs.continuous import EXTENT, ContinuousEnv
from torchrl_automaton.envs.registry import make_env
from torchrl_automaton.labelled_env import check_batch_size, check_env_protocol, check_time_limit
from torchrl_automaton.transforms import LabelingTransform

__all__ = ["AutomatonGymEnv", "LabelledGymEnv", "gym_id", "gym_labelled_env", "register_gym_envs"]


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


class _EntryTransform(Transform):
    """Write ``out_key`` = ``fn(*in_keys entries)`` on every step (and on a reset unless
    ``reset_value`` is given), checked against ``spec``'s dtype and shape."""

    def __init__(self, fn: Callable[..., torch.Tensor], in_keys: Sequence[NestedKey], out_key: str,
                 spec: Callable[[torch.Size, Any], Any], reset_value: bool | None = None) -> None:
        if not callable(fn):
            raise TypeError(f"the {out_key} function must be callable, got {type(fn).__name__}")
        super().__init__(in_keys=[unravel_key(k) for k in in_keys], out_keys=[out_key])
        self.fn, self.out_key, self.spec, self.reset_value = fn, out_key, spec, reset_value

    def _compute(self, tensordict: TensorDictBase, where: str) -> torch.Tensor:
        missing = [k for k in self.in_keys if tensordict.get(k, None) is None]
        if missing:
            raise ValueError(f"the {self.out_key} function reads {missing}, which the {where} lacks "
                             f"(entries: {sorted(map(str, tensordict.keys(True, True)))})")
        value = torch.as_tensor(self.fn(*(tensordict.get(k) for k in self.in_keys)), device=tensordict.device)
        spec = self.spec(tensordict.batch_size, tensordict.device)
        if value.dtype != spec.dtype and not (spec.dtype == torch.long and not value.is_floating_point()
                                              and value.dtype != torch.bool):
            raise ValueError(f"the {self.out_key} function must return {spec.dtype} values, got {value.dtype}")
        if value.numel() != spec.shape.numel():
            raise ValueError(f"the {self.out_key} function must return shape {tuple(spec.shape)}, got "
                             f"{tuple(value.shape)}")
        value = value.reshape(spec.shape).to(spec.dtype)
        if not spec.is_in(value):
            raise ValueError(f"the {self.out_key} function returned values outside {spec}")
        return value

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        if self.reset_value is None:
            value = self._compute(tensordict_reset, "reset output")
        else:
            spec = self.spec(tensordict_reset.batch_size, tensordict_reset.device)
            value = torch.full(spec.shape, self.reset_value, dtype=spec.dtype, device=tensordict_reset.device)
        tensordict_reset.set(self.out_key, value)
        return tensordict_reset

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        next_tensordict.set(self.out_key, self._compute(next_tensordict, "step output"))
        return next_tensordict

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        observation_spec[self.out_key] = self.spec(observation_spec.shape, observation_spec.device)
        return observation_spec


class _OneHotObservation(Transform):
    """A ``Discrete`` observation space's index ``observation`` (long ``[*B]``) as float one-hot ``[*B, n]``."""

    def __init__(self, n: int) -> None:
        super().__init__(in_keys=["observation"], out_keys=["observation"])
        self.n = n

    def _apply_transform(self, observation: torch.Tensor) -> torch.Tensor:
        return torch.nn.functional.one_hot(observation.long(), self.n).to(torch.float32)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        shape = (*observation_spec.shape, self.n)
        observation_spec["observation"] = Bounded(0.0, 1.0, shape=shape, dtype=torch.float32,
                                                  device=observation_spec.device)
        return observation_spec


class _ThreadKeepingSerialEnv(SerialEnv):
    """A ``SerialEnv`` whose ``close`` leaves torch's thread count as it found it: torchrl's
    raises it back towards the count at torchrl's import, which undid an entry point's
    ``torch.set_num_threads(1)`` and ran the rest of a run 2.5x slower on 2 cores."""

    def close(self, *, raise_if_closed: bool = True) -> None:
        threads = torch.get_num_threads()
        super().close(raise_if_closed=raise_if_closed)
        torch.set_num_threads(threads)


class _InfoEntries(default_info_dict_reader):
    """The gym env's ``info[key]`` as entries of the declared dtypes; python scalars too (a
    wrapper's ``info["fuel"] = True``), which torchrl's own reader cannot take."""

    def __init__(self, dtypes: dict[str, torch.dtype]) -> None:
        super().__init__(list(dtypes), spec={key: Unbounded((), dtype=dtype) for key, dtype in dtypes.items()})
        self.dtypes = dtypes

    def __call__(self, info_dict: dict[str, Any], tensordict: TensorDictBase) -> TensorDictBase:
        missing = [key for key in self.dtypes if key not in info_dict]
        if missing:
            raise ValueError(f"info_keys names {missing} but the gym env's info has {sorted(info_dict)}")
        for key, dtype in self.dtypes.items():
            tensordict.set(key, torch.as_tensor(np.asarray(info_dict[key])).to(dtype).reshape(()))
        return tensordict


def _gym_env(env: str | Callable[[], gymnasium.Env], info_keys: dict[str, torch.dtype], time_limit: int,
             **gym_kwargs: Any):
    """One TorchRL env of the gymnasium id or of the factory's ``gymnasium.Env``, truncated at
    ``time_limit``."""
    if isinstance(env, str):
        out = GymEnv(env, categorical_action_encoding=True, **gym_kwargs)
    else:
        made = env()
        if not isinstance(made, gymnasium.Env):
            raise TypeError(f"the env factory must return a gymnasium.Env, got {type(made).__name__}")
        own = getattr(made.spec, "max_episode_steps", None)
        if own is not None and own != time_limit:
            raise ValueError(f"time_limit={time_limit} but the factory's env truncates at max_episode_steps={own}")
        out = GymWrapper(made if own is not None else gymnasium.wrappers.TimeLimit(made, time_limit),
                         categorical_action_encoding=True)
    return out.set_info_dict_reader(_InfoEntries(info_keys)) if info_keys else out


class LabelledGymEnv(TransformedEnv):
    """A gymnasium env as a labelled env (build it with :func:`gym_labelled_env`): a
    ``TransformedEnv`` with the protocol's ``alphabet``, ``time_limit`` and, when given,
    ``task_dfa()``."""

    def __init__(self, env, transform, *, alphabet: tuple[str, ...], time_limit: int, dfa: DFA | None) -> None:
        super().__init__(env, transform)
        self._labelled = (alphabet, time_limit, dfa)

    @property
    def alphabet(self) -> tuple[str, ...]:
        """Event names; index 0 is ``"none"``."""
        return self._labelled[0]

    @property
    def time_limit(self) -> int:
        """Steps after which the gymnasium env truncates an episode."""
        return self._labelled[1]

    def task_dfa(self) -> DFA | None:
        """The ground-truth task automaton given to :func:`gym_labelled_env`, or ``None``."""
        dfa = self._labelled[2]
        return None if dfa is None else DFA(dfa.delta.clone(), dfa.accepting.clone(), dfa.dead.clone(), dfa.alphabet)


def gym_labelled_env(
    env_id: str | Callable[[], gymnasium.Env],
    *,
    alphabet: Sequence[str],
    label: Callable[..., torch.Tensor],
    success: Callable[..., torch.Tensor],
    position: Callable[..., torch.Tensor] | None = None,
    num_positions: int | None = None,
    label_keys: Sequence[NestedKey] = ("observation",),
    success_keys: Sequence[NestedKey] = ("reward",),
    position_keys: Sequence[NestedKey] = ("observation",),
    events: bool = True,
    time_limit: int | None = None,
    info_keys: dict[str, torch.dtype] | None = None,
    task_dfa: DFA | None = None,
    batch_size: int | Sequence[int] = 1,
    seed: int | None = None,
    **gym_kwargs: Any,
) -> LabelledGymEnv:
    """Turn gymnasium env ``env_id`` into a labelled env (the env protocol, ``docs/envs.md``).

    ``env_id`` is a gymnasium id, or a function that builds a ``gymnasium.Env`` (wrappers
    included: one that remembers history can write it into ``info``). ``batch_size`` copies of
    ``GymEnv(env_id, **gym_kwargs)`` (or ``GymWrapper(env_id())``) run side by side (a ``SerialEnv``),
    with index actions for a ``Discrete`` action space (``Categorical``, as the tabular agents
    need) and a float ``observation`` (one-hot ``[N, n]`` for a ``Discrete`` observation space).
    Three user functions add the protocol's keys, each reading the entries its
    ``*_keys`` name (the step's output; tensors with the batch shape ``[N]``):

    * ``label(*label_keys) -> long [N]``: the symbol index in ``alphabet``, through
      :class:`~torchrl_automaton.transforms.LabelingTransform` (``events=True``: ``label``
      describes the region the agent is in, and the symbol is emitted on entering it);
    * ``success(*success_keys) -> bool [N]``: ground-truth task completion on this step
      (``False`` at a reset); by default it reads the gym env's own ``reward``;
    * ``position(*position_keys) -> long [N]`` in ``[0, num_positions)``, optional: the discrete
      state that tabular agents and the surrogate's φ_s use.

    ``info_keys`` (``{name: dtype}``) makes ``info[name]`` an entry of the step's output (and of
    the reset's) that the three functions can read through their ``*_keys``: a success that
    depends on history (fuel before delivery) is a wrapper that tracks it and writes it to
    ``info``, then ``success_keys=("delivered",)`` (docs/envs.md, "Designing events").

    ``time_limit`` defaults to the gymnasium registration's ``max_episode_steps`` (a factory's
    env needs it given); given, it is applied (``max_episode_steps=time_limit``, a ``TimeLimit``
    around a factory's env), and one that disagrees with the env's own limit is refused.

    Example:
        >>> import torch
        >>> from torchrl.envs.utils import check_env_specs
        >>> from torchrl_automaton.envs import check_env_protocol, gym_labelled_env
        >>> symbols = torch.zeros(16, dtype=torch.long)
        >>> symbols[15], symbols[[5, 7, 11, 12]] = 1, 2      # the goal; the holes
        >>> env = gym_labelled_env("FrozenLake-v1", alphabet=("none", "goal", "hole"), is_slippery=False,
        ...                        label=lambda obs: symbols[obs.argmax(-1)], success=lambda reward: reward > 0,
        ...                        position=lambda obs: obs.argmax(-1), num_positions=16, batch_size=2, seed=0)
        >>> check_env_specs(env)
        >>> env.time_limit, check_env_protocol(env).batch_size
        (100, torch.Size([2]))
        >>> down, right = torch.tensor([1, 1]), torch.tensor([2, 2])
        >>> out = env.rollout(6, actions=[down, down, right, down, right, right])
        >>> out["next", "position"][0].tolist(), out["next", "label"][0].tolist(), bool(out["next", "success"][0, -1])
        ([4, 8, 9, 13, 14, 15], [0, 0, 0, 0, 0, 1], True)
    """
    if not isinstance(env_id, str) and not callable(env_id):
        raise TypeError(f"env_id must be a gymnasium id (str) or a function building a gymnasium.Env, "
                        f"got {type(env_id).__name__}")
    info_keys = dict(info_keys or {})
    if not all(isinstance(k, str) and isinstance(v, torch.dtype) for k, v in info_keys.items()):
        raise TypeError(f"info_keys must map info names (str) to torch dtypes, got {info_keys!r}")
    batch = check_batch_size(batch_size)
    if len(batch) != 1:
        raise ValueError(f"batch_size must be one number of gym envs side by side (N or [N]), got {batch_size!r}")
    if (position is None) != (num_positions is None):
        raise ValueError("position and num_positions go together: the position function's values lie in "
                         "[0, num_positions)")
    if num_positions is not None and (isinstance(num_positions, bool) or not isinstance(num_positions, int)
                                      or num_positions < 1):
        raise ValueError(f"num_positions must be a positive int, got {num_positions!r}")
    if isinstance(env_id, str):
        registered = gymnasium.spec(env_id).max_episode_steps
        steps = gym_kwargs.setdefault("max_episode_steps", registered if time_limit is None else time_limit)
        if time_limit is not None and steps != time_limit:
            raise ValueError(f"time_limit={time_limit} but max_episode_steps={steps}: the gym env would truncate "
                             "at the other; pass one of them")
        time_limit = steps
    elif gym_kwargs:
        raise ValueError(f"gym keyword arguments {sorted(gym_kwargs)} go to gymnasium.make, but env_id is a "
                         "factory: give them to the factory")
    if time_limit is None:
        raise ValueError(f"{env_id!r} has no max_episode_steps (a factory's env: none known before it is built); "
                         "pass time_limit")
    check_time_limit(time_limit)
    alphabet = tuple(alphabet)
    if task_dfa is not None and tuple(task_dfa.alphabet) != alphabet:
        raise ValueError(f"task_dfa's alphabet {task_dfa.alphabet} differs from alphabet {alphabet}")
    base = _ThreadKeepingSerialEnv(batch[0], functools.partial(_gym_env, env_id, info_keys, time_limit,
                                                                      **gym_kwargs))
    # started now: an unstarted SerialEnv recurses on a lookup of an attribute it lacks (grid_shape, ...)
    base.start()
    transforms = []
    observation = base.observation_spec.get("observation", None)
    if isinstance(observation, Categorical) and observation.shape == batch:
        transforms.append(_OneHotObservation(int(observation.space.n)))
    elif observation is not None and not observation.dtype.is_floating_point:
        transforms.append(DTypeCastTransform(observation.dtype, torch.float32, in_keys=["observation"]))
    transforms.append(LabelingTransform(label, alphabet, list(label_keys), events=events))
    transforms.append(_EntryTransform(success, success_keys, "success", lambda shape, device: Categorical(
        2, shape=(*shape, 1), dtype=torch.bool, device=device), reset_value=False))
    if position is not None:
        transforms.append(_EntryTransform(position, position_keys, "position", lambda shape, device: Categorical(
            num_positions, shape=shape, dtype=torch.long, device=device)))
    env = LabelledGymEnv(base, Compose(*transforms), alphabet=alphabet, time_limit=time_limit, dfa=task_dfa)
    if seed is not None:
        env.set_seed(seed)
    return check_env_protocol(env)
