"""The env protocol (DESIGN.md, "The env protocol") and the base class of the library's envs.

A *labelled env* is a batched TorchRL ``EnvBase`` that tells the pipeline which event each step
was: :class:`LabelledEnv` states what one provides, :func:`check_env_protocol` checks an env
against it, and :class:`LabelledEnvBase` is the shared part of the envs the library ships
(``GridEnv``, ``ContinuousEnv``, ``SurrogateEnv``): their specs, the reset template, the seeded
generator and the checks of ``batch_size``, ``time_limit``, partial steps and index actions.

This module sits beside the packages, not inside ``envs/``, because ``surrogate/`` builds its
env on it and must not import ``envs/`` (DESIGN.md, "Layout"). See ``docs/envs.md``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Protocol, runtime_checkable

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, OneHot, TensorSpec, Unbounded
from torchrl.envs import EnvBase

__all__ = ["LabelledEnv", "LabelledEnvBase", "check_batch_size", "check_env_protocol", "check_time_limit",
           "ground_truth_dfa"]


@runtime_checkable
class LabelledEnv(Protocol):
    """What a user's env provides to run through the pipeline (structural: no base class needed).

    A batched ``EnvBase`` (``batch_size=[N]``) with

    * ``alphabet``: tuple of event names, index 0 = ``"none"``;
    * ``time_limit``: the step after which an episode is truncated (int);
    * optionally ``task_dfa()`` (the ground-truth task automaton, for ``dfa_source=ground_truth``
      and the learned DFA's comparison; an env may also return ``None`` from it, see
      :func:`ground_truth_dfa`) and ``optimal_episode_length()``;
    * observation keys ``observation`` (float ``[*B, d]``), ``label`` (long ``[*B]``, a
      ``Categorical(len(alphabet))``), ``success`` (bool ``[*B, 1]``) and, for tabular agents
      and the surrogate's φ_s, ``position`` (long ``[*B]``, a discrete state index, or float
      ``[*B, d]`` with an abstraction that discretizes it).

    ``isinstance(env, LabelledEnv)`` checks the attributes only; :func:`check_env_protocol`
    also checks the keys and their specs.

    Example:
        >>> from torchrl_automaton.envs import make_env
        >>> from torchrl_automaton.labelled_env import LabelledEnv
        >>> isinstance(make_env("officeworld"), LabelledEnv)
        True
    """

    batch_size: torch.Size

    @property
    def alphabet(self) -> tuple[str, ...]: ...

    @property
    def time_limit(self) -> int: ...

    @property
    def observation_spec(self) -> Composite: ...

    @property
    def action_spec(self) -> TensorSpec: ...

    def reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase: ...

    def step(self, tensordict: TensorDictBase) -> TensorDictBase: ...

    def set_seed(self, seed: int | None = None, *args, **kwargs): ...


def check_env_protocol(env: EnvBase, *, success: bool = True) -> EnvBase:
    """Return ``env`` if it satisfies :class:`LabelledEnv` (keys and specs included), else raise.

    ``success=False`` checks a teacher-side env such as ``SurrogateEnv``, whose episodes end only
    by the DFA or the time limit and which therefore writes no ``success``.

    Example:
        >>> from torchrl.envs import GymEnv
        >>> from torchrl_automaton.envs import make_env
        >>> from torchrl_automaton.labelled_env import check_env_protocol
        >>> env = check_env_protocol(make_env("dungeon_quest", batch_size=[2]))
        >>> check_env_protocol(GymEnv("CliffWalking-v1"))
        Traceback (most recent call last):
        ...
        TypeError: the env must expose its event names as env.alphabet (a tuple, index 0 = 'none'); GymEnv has none
    """
    name = type(env).__name__
    if not isinstance(env, EnvBase):
        raise TypeError(f"a labelled env must be a torchrl EnvBase, got {name}")
    alphabet = getattr(env, "alphabet", None)
    if alphabet is None:
        raise TypeError(f"the env must expose its event names as env.alphabet (a tuple, index 0 = 'none'); "
                        f"{name} has none")
    if not isinstance(alphabet, tuple) or not alphabet or not all(isinstance(a, str) for a in alphabet):
        raise TypeError(f"env.alphabet must be a non-empty tuple of str, got {alphabet!r}")
    if alphabet[0] != "none":
        raise ValueError(f"env.alphabet[0] must be 'none' (label 0 = nothing happened), got {alphabet[0]!r}")
    check_time_limit(getattr(env, "time_limit", None), "env.time_limit")
    B, spec = env.batch_size, env.observation_spec
    missing = [k for k in ("observation", "label") + (("success",) if success else ()) if k not in spec.keys()]
    if missing:
        raise ValueError(f"{name}'s observation spec lacks {missing} (it has {sorted(map(str, spec.keys()))})")
    label = spec["label"]
    if not isinstance(label, Categorical) or isinstance(label, OneHot) or label.shape != B \
            or label.dtype != torch.long or int(label.space.n) != len(alphabet):
        raise ValueError(f"'label' must be a long Categorical({len(alphabet)}) of shape {tuple(B)} (one symbol "
                         f"index per row), got {label}")
    if success and (spec["success"].shape != (*B, 1) or spec["success"].dtype != torch.bool):
        raise ValueError(f"'success' must be bool of shape {(*B, 1)}, got {spec['success']}")
    if "position" in spec.keys():
        position = spec["position"]
        discrete = isinstance(position, Categorical) and not isinstance(position, OneHot) and position.shape == B
        if not discrete and not (position.dtype.is_floating_point and len(position.shape) == len(B) + 1):
            raise ValueError(f"'position' must be a Categorical index of shape {tuple(B)} or a float [*B, d] "
                             f"point, got {position}")
    return env


def ground_truth_dfa(env: EnvBase):
    """``env.task_dfa()``, or ``None`` where the env has no such method or it returns ``None``.

    Example:
        >>> from torchrl.envs import GymEnv
        >>> from torchrl_automaton.envs import make_env
        >>> from torchrl_automaton.labelled_env import ground_truth_dfa
        >>> ground_truth_dfa(make_env("officeworld")).num_states, ground_truth_dfa(GymEnv("CliffWalking-v1"))
        (5, None)
    """
    task_dfa = getattr(env, "task_dfa", None)
    return task_dfa() if callable(task_dfa) else None


def check_batch_size(batch_size) -> torch.Size:
    """``batch_size`` (an int or a sequence of positive ints) as a ``torch.Size``, or raise.

    Example:
        >>> from torchrl_automaton.labelled_env import check_batch_size
        >>> check_batch_size(8), check_batch_size([2, 3])
        (torch.Size([8]), torch.Size([2, 3]))
    """
    if isinstance(batch_size, bool) or not isinstance(batch_size, (int, Sequence, torch.Size)):
        raise TypeError(f"batch_size must be an int or a sequence of ints, got {type(batch_size).__name__}")
    dims = [batch_size] if isinstance(batch_size, int) else list(batch_size)
    if any(isinstance(d, bool) or not isinstance(d, int) for d in dims):
        raise TypeError(f"batch_size must be an int or a sequence of ints, got {batch_size!r}")
    if any(d < 1 for d in dims):
        raise ValueError(f"batch_size entries must be >= 1, got {batch_size!r}")
    return torch.Size(dims)


def check_time_limit(time_limit, name: str = "time_limit") -> int:
    """``time_limit`` if it is an int ``>= 1``, else raise (``name`` names it in the message)."""
    if isinstance(time_limit, bool) or not isinstance(time_limit, int):
        raise TypeError(f"{name} must be an int, got {type(time_limit).__name__}")
    if time_limit < 1:
        raise ValueError(f"{name} must be >= 1, got {time_limit}")
    return time_limit


class LabelledEnvBase(EnvBase):
    """The shared part of the library's labelled envs: specs, reset template, seeding, checks.

    A subclass calls ``super().__init__(batch_size=..., device=...)``, builds its tables and then
    :meth:`_init_labelled` with its ``observation``, ``position`` and ``action`` specs and its
    extra entries; :meth:`_reset` then only needs :meth:`_start` and :meth:`_step` returns
    :meth:`_output`. A subclass defines ``alphabet`` (the ``label`` spec's size) and
    ``time_limit`` (the bound of ``elapsed_steps``, state that every subclass carries, as it does
    the done flags). All randomness comes from ``self._rng``, seeded by ``set_seed`` (at
    construction: ``seed``, or a draw from torch's global generator).

    Example:
        >>> import torch
        >>> from torchrl.data import Bounded, Categorical
        >>> from torchrl.envs.utils import check_env_specs
        >>> from torchrl_automaton.labelled_env import LabelledEnvBase, check_env_protocol
        >>> class Corridor(LabelledEnvBase):
        ...     '''Cells 0..4; entering cell 4 is the event "end" and a success.'''
        ...     alphabet, time_limit = ("none", "end"), 10
        ...     def __init__(self, batch_size=(1,), seed=None):
        ...         super().__init__(batch_size=batch_size)
        ...         B = self.batch_size
        ...         self._init_labelled(observation=Bounded(0.0, 1.0, (*B, 1), dtype=torch.float32),
        ...                             position=Categorical(5, B, dtype=torch.long),
        ...                             action=Categorical(2, B, dtype=torch.long), success=True, seed=seed)
        ...     def _start(self):
        ...         zeros = torch.zeros(self.batch_size, dtype=torch.long)
        ...         return {"position": zeros, "observation": zeros.unsqueeze(-1).float()}
        ...     def _step(self, td):
        ...         self._check_full_step(td)
        ...         move = self._index_action(td.get("action"), 2) * 2 - 1
        ...         pos = (td.get("position") + move).clamp(0, 4)
        ...         success = ((pos == 4) & (td.get("position") != 4)).unsqueeze(-1)
        ...         elapsed = td.get("elapsed_steps") + 1
        ...         truncated = (elapsed >= self.time_limit).unsqueeze(-1) & ~success
        ...         return self._output(observation=pos.unsqueeze(-1) / 4.0, position=pos,
        ...                             label=success.squeeze(-1).long(), success=success,
        ...                             elapsed_steps=elapsed, reward=success.float(), done=success | truncated,
        ...                             terminated=success, truncated=truncated)
        >>> env = check_env_protocol(Corridor(batch_size=[3], seed=0))
        >>> check_env_specs(env)
        >>> env.rollout(4, lambda td: td.set("action", torch.ones(3, dtype=torch.long)))["next", "label"][0].tolist()
        [0, 0, 0, 1]
    """

    #: names the env in error messages
    name: str = "env"

    def __init__(self, *, batch_size: int | Sequence[int] = (1,), device: torch.device | str = "cpu") -> None:
        super().__init__(device=device, batch_size=check_batch_size(batch_size))
        self._rng = torch.Generator(device=self.device)

    def _init_labelled(
        self,
        *,
        observation: TensorSpec,
        position: TensorSpec,
        action: TensorSpec,
        success: bool,
        entries: Mapping[str, TensorSpec] | None = None,
        state: Sequence[str] = (),
        reset: Mapping[str, torch.Tensor] | None = None,
        seed: int | None,
    ) -> None:
        """Install the specs and the reset template, then seed.

        Args:
            observation, position, action: the batched specs of those keys.
            success: whether the env writes ``success`` (bool ``[*B, 1]``; ``False`` at a reset).
            entries: further observation entries (after ``label`` and ``success``), in order.
            state: which of ``entries`` are also state (carried from step to step, like
                ``position`` and ``elapsed_steps``).
            reset: the constant value of each of ``entries`` at a reset (batched tensors).
            seed: seeds ``self._rng``; ``None`` draws one from torch's global generator.
        """
        B, dev = self.batch_size, self.device
        entries, reset = dict(entries or {}), dict(reset or {})
        if set(state) - set(entries) or set(reset) != set(entries):
            raise ValueError(f"state {list(state)} and reset {sorted(reset)} must name entries of {sorted(entries)}")
        flag = Categorical(2, shape=(*B, 1), dtype=torch.bool, device=dev)
        observed = {"observation": observation, "position": position,
                    "label": Categorical(len(self.alphabet), shape=B, dtype=torch.long, device=dev),
                    **({"success": flag.clone()} if success else {}), **entries,
                    "elapsed_steps": Bounded(0, self.time_limit, shape=B, dtype=torch.long, device=dev)}
        self.observation_spec = Composite(observed, shape=B, device=dev)
        self.state_spec = Composite({k: observed[k].clone() for k in ("position", *state, "elapsed_steps")},
                                    shape=B, device=dev)
        self.action_spec = action
        self.reward_spec = Unbounded(shape=(*B, 1), dtype=torch.float32, device=dev)
        self.done_spec = Composite(done=flag.clone(), terminated=flag.clone(), truncated=flag.clone(), shape=B,
                                   device=dev)
        # constant parts of a reset, built once: a reset is then one clone
        zeros = torch.zeros(B, dtype=torch.long, device=dev)
        falses = torch.zeros((*B, 1), dtype=torch.bool, device=dev)
        self._reset_template = {"label": zeros, **({"success": falses} if success else {}), **reset,
                                "elapsed_steps": zeros, "done": falses, "terminated": falses, "truncated": falses}
        self.set_seed(seed if seed is not None else int(torch.empty((), dtype=torch.int64).random_()))

    def _start(self) -> dict[str, torch.Tensor]:
        """The varying part of a reset of every row: ``position``, ``observation`` (batched)."""
        raise NotImplementedError

    def _set_seed(self, seed: int | None) -> None:
        if seed is not None:
            self._rng.manual_seed(int(seed))

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        start = self._start()
        mask = None if tensordict is None else tensordict.get("_reset", None)
        if mask is not None and not bool(mask.all()):
            # partial reset: torchrl only reads these values (torch.where), no copy needed
            source = dict(self._reset_template)
        else:
            source = {k: v.clone() for k, v in self._reset_template.items()}
        source.update(start)
        return TensorDict._new_unsafe(source, batch_size=self.batch_size, device=self.device)

    def _output(self, **entries: torch.Tensor) -> TensorDictBase:
        """A step's output TensorDict of batched ``entries`` (built without checks: they are the env's own)."""
        return TensorDict._new_unsafe(entries, batch_size=self.batch_size, device=self.device)

    def _check_full_step(self, tensordict: TensorDictBase) -> None:
        # torchrl's "_step" mask asks to advance only some rows; stepping them all would be wrong
        mask = tensordict.get("_step", None)
        if mask is not None and not bool(mask.all()):
            raise ValueError(f"{self.name}: partial steps ('_step' mask) are not supported; step every row")

    def _index_action(self, action: torch.Tensor, n: int, meaning: str = "") -> torch.Tensor:
        """``action`` if it is an integer index tensor ``[*B]`` in ``[0, n)``, else raise.

        ``meaning`` (e.g. ``" (up, down, left, right)"``) follows the range in the message.
        """
        if action.is_floating_point() or action.dtype == torch.bool:
            raise TypeError(f"{self.name}: action must be an integer tensor (one integer index per env), got dtype "
                            f"{action.dtype}")
        if action.shape != self.batch_size:
            raise ValueError(f"{self.name}: action must have shape {tuple(self.batch_size)} (one index per env), "
                             f"got {tuple(action.shape)}")
        lo, hi = torch.aminmax(action)
        if lo.item() < 0 or hi.item() >= n:
            raise ValueError(f"{self.name}: action indices must lie in [0, {n - 1}]{meaning}, "
                             f"got range [{int(lo)}, {int(hi)}]")
        return action
