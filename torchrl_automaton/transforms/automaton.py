"""The task automaton as a TorchRL transform: the state of the product MDP ``env ⊗ DFA`` (paper Eq. 4).

Everything a step needs is tabulated per ``(ω, σ)`` at construction, so that a step is one
flat index and a few gathers whatever the batch size (see ``benchmarks/transform.py``).
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import Categorical, Composite, OneHot
from torchrl.envs.transforms import Transform

from torchrl_automaton.automata import DFA
from torchrl_automaton.transforms.keys import renamed_keys, specs_changed

__all__ = ["AutomatonTransform"]


def _reset_key(done_key: NestedKey) -> NestedKey:
    return "_reset" if isinstance(done_key, str) else (*done_key[:-1], "_reset")


def _as_batch(flag: torch.Tensor, batch_shape: torch.Size) -> torch.Tensor:
    """A done/reset flag ``[*B]`` or ``[*B, 1, ...]`` reduced to ``[*B]``."""
    if flag.shape == batch_shape:
        return flag
    return flag.reshape(*batch_shape, -1).any(-1)


def _like(values: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """``values [*B]`` broadcast to ``target``'s shape ``[*B, ...]`` (e.g. ``[*B, 1]``)."""
    if values.shape != target.shape:
        values = values.reshape(*values.shape, *([1] * (target.ndim - values.ndim))).expand_as(target)
    return values


class AutomatonTransform(Transform):
    """Track the task automaton's state ω along an environment, and end episodes on accept/dead.

    On reset ω is the initial state 0 (the label emitted by the reset itself is ignored: no step
    was taken). On every step ω' = ``dfa.delta[ω, σ]`` with σ the step's label, written under
    ``"automaton_state"`` (long ``[*B]``) and, with ``onehot=True``, ``"automaton_onehot"``
    (float ``[*B, Q]``). ω is declared in the observation spec *and* in the state spec, so
    ``step_mdp``, rollouts, collectors and ``SerialEnv``/``ParallelEnv`` carry it; partial resets
    reset only the rows whose ``"_reset"`` flag is set. Any batch shape works.

    The label (``label_key``, default ``"label"``) may be an index ``[*B]`` / ``[*B, 1]`` of an
    integer dtype, or one-hot ``[*B, Σ]`` (what ``GymEnv`` makes of a ``Discrete`` space).
    With ``check_labels`` (default) a label outside ``[0, Σ)`` or a malformed one-hot raises
    ``ValueError`` instead of silently indexing another row (negative indices would wrap).

    With ``terminate`` (default), entering an accepting or a dead state sets ``"terminated"``
    and ``"done"`` (OR-ed with the environment's own flags). The reward is left alone: the
    product reward of paper Eq. 4 is :class:`~torchrl_automaton.transforms.ProductReward`,
    placed after this transform (it reads ω before and after the step).

    Offline relabelling: calling the transform on a stored trajectory batch ``[..., T]``
    (see :meth:`forward`) recomputes ω, the one-hot and the automaton's termination exactly as
    the online transform would have written them (a ``ProductReward`` called next recomputes
    the reward).

    Keys are set with keyword arguments or :meth:`set_keys` (``label``, ``automaton_state``,
    ``automaton_onehot``, ``done``, ``terminated``).

    Args:
        dfa: the task automaton.
        label_key: where the step's symbol is read (in ``"next"``).

    Keyword Args:
        onehot: also write ``automaton_onehot``.
        terminate: accepting and dead states end the episode.
        check_labels: validate labels (one reduction per step; turn off only for trusted labels).

    Example:
        >>> import torch
        >>> from torchrl.envs import GymEnv, TransformedEnv, Compose
        >>> from torchrl_automaton.automata import DFA
        >>> from torchrl_automaton.transforms import AutomatonTransform, LabelingTransform
        >>> # FrozenLake 4x4: reach the goal (cell 15) after visiting the top-right cell 3.
        >>> symbol_of_cell = torch.zeros(16, dtype=torch.long)
        >>> symbol_of_cell[3], symbol_of_cell[15] = 1, 2
        >>> symbol_of_cell[[5, 7, 11, 12]] = 3
        >>> dfa = DFA.from_transitions(4, ("none", "flag", "goal", "hole"),
        ...     {(0, 1): 1, (1, 2): 2, (0, 2): 3, (0, 3): 3, (1, 3): 3}, accepting=[2], dead=[3])
        >>> env = TransformedEnv(GymEnv("FrozenLake-v1", is_slippery=False), Compose(
        ...     LabelingTransform(lambda obs: symbol_of_cell[obs.argmax(-1)], dfa.alphabet),
        ...     AutomatonTransform(dfa, onehot=True)))
        >>> left, down, right = torch.eye(4, dtype=torch.long)[[0, 1, 2]]
        >>> actions = torch.stack([right] * 3 + [left] + [down] * 3 + [right])  # via cell 3 to 15
        >>> rollout = env.rollout(8, actions=actions)
        >>> rollout["next", "label"].tolist()
        [0, 0, 1, 0, 0, 0, 0, 2]
        >>> rollout["next", "automaton_state"].tolist()
        [0, 0, 1, 1, 1, 1, 1, 2]
        >>> rollout["next", "automaton_onehot"][-1].tolist()
        [0.0, 0.0, 1.0, 0.0]
        >>> rollout["next", "terminated"].squeeze(-1).tolist()  # the accepting state ends the episode
        [False, False, False, False, False, False, False, True]
    """

    @dataclass
    class _AcceptedKeys:
        """Tensordict keys of :class:`AutomatonTransform`, set with :meth:`AutomatonTransform.set_keys`.

        Attributes:
            label: the step's symbol, read from ``"next"``. Defaults to ``"label"``.
            automaton_state: ω, long ``[*B]``. Defaults to ``"automaton_state"``.
            automaton_onehot: one-hot ω, float ``[*B, Q]``. Defaults to ``"automaton_onehot"``.
            done, terminated: flags set on accept/dead. Default ``"done"``, ``"terminated"``.
        """

        label: NestedKey = "label"
        automaton_state: NestedKey = "automaton_state"
        automaton_onehot: NestedKey = "automaton_onehot"
        done: NestedKey = "done"
        terminated: NestedKey = "terminated"

    def __init__(
        self,
        dfa: DFA,
        label_key: NestedKey = "label",
        *,
        onehot: bool = False,
        terminate: bool = True,
        check_labels: bool = True,
        automaton_state_key: NestedKey = "automaton_state",
        automaton_onehot_key: NestedKey = "automaton_onehot",
        done_key: NestedKey = "done",
        terminated_key: NestedKey = "terminated",
    ) -> None:
        if not isinstance(dfa, DFA):
            raise TypeError(f"dfa must be a torchrl_automaton DFA, got {type(dfa).__name__}")
        super().__init__()
        self.dfa = dfa
        self.onehot = bool(onehot)
        self.terminate = bool(terminate)
        self.check_labels = bool(check_labels)
        self.tensor_keys = self._AcceptedKeys()
        self.set_keys(label=label_key, automaton_state=automaton_state_key,
                      automaton_onehot=automaton_onehot_key, done=done_key, terminated=terminated_key)

        num_states, num_symbols = dfa.num_states, dfa.alphabet_size
        successor = dfa.delta
        terminal = (dfa.accepting | dfa.dead)[successor] & self.terminate
        # Flat [Q·Σ] tables indexed by ω·Σ + σ: one index computation serves both gathers.
        self.register_buffer("next_state_table", successor.reshape(-1).clone(), persistent=False)
        self.register_buffer("terminal_table", terminal.reshape(-1), persistent=False)
        self.register_buffer("onehot_table", torch.eye(num_states), persistent=False)
        self.num_states, self.num_symbols = num_states, num_symbols
        self._cache_tables()

    # ------------------------------------------------------------------ keys
    def set_keys(self, **kwargs: NestedKey) -> AutomatonTransform:
        """Rename tensordict entries, e.g. ``set_keys(label="symbol", done=("agent", "done"))``.

        ``None`` restores a default. Returns the transform. Specs of an env holding the
        transform are rebuilt on next access.
        """
        self.tensor_keys = renamed_keys(self, kwargs)
        keys = self.tensor_keys
        self.in_keys = [keys.label]
        self.out_keys = ([keys.automaton_state] + ([keys.automaton_onehot] if self.onehot else [])
                         + ([keys.done, keys.terminated] if self.terminate else []))
        specs_changed(self)
        return self

    # ------------------------------------------------------------------ labels
    def _symbols(self, label: torch.Tensor | None, batch_shape: torch.Size) -> torch.Tensor:
        """Label entry → long symbols ``[*B]`` (index or one-hot input), validated."""
        key = self.tensor_keys.label
        if label is None:
            raise ValueError(f"label entry {key!r} is missing from the step's output; the env (or a "
                             "LabelingTransform placed before this transform) must write it")
        shape = label.shape
        ndim = len(batch_shape)
        trailing = shape[-1] if len(shape) == ndim + 1 and shape[:ndim] == batch_shape else None
        if trailing == self.num_symbols:
            if self.check_labels:
                binary = (label == 0) | (label == 1)
                if not bool(binary.all() & (label.sum(-1) == 1).all()):
                    raise ValueError(f"label {key!r} has a trailing dimension of size Σ={self.num_symbols} "
                                     "so it is read as one-hot, but some rows are not one-hot (exactly one 1)")
            return label.to(torch.uint8).argmax(-1) if label.dtype == torch.bool else label.argmax(-1)
        if shape != batch_shape and trailing != 1:
            raise ValueError(f"label {key!r} must have shape {tuple(batch_shape)} (index), "
                             f"{(*batch_shape, 1)} (index) or {(*batch_shape, self.num_symbols)} (one-hot), "
                             f"got {tuple(shape)}")
        if label.is_floating_point() or label.is_complex() or label.dtype == torch.bool:
            raise TypeError(f"label {key!r} must be an integer symbol index (or one-hot [*B, "
                            f"{self.num_symbols}]), got dtype {label.dtype}")
        symbols = label if trailing is None else label.reshape(batch_shape)
        if self.check_labels and symbols.numel():
            low, high = (int(x) for x in symbols.aminmax())
            if low < 0 or high >= self.num_symbols:
                raise ValueError(f"label {key!r} must lie in the DFA alphabet [0, {self.num_symbols}) "
                                 f"{self.dfa.alphabet}, got values in [{low}, {high}]")
        return symbols if symbols.dtype == torch.long else symbols.long()

    # ------------------------------------------------------------------ online
    def _apply(self, fn, *args, **kwargs):
        # .to()/.cuda() move the buffers; the plain-attribute copies must follow them.
        out = super()._apply(fn, *args, **kwargs)
        self._cache_tables()
        return out

    def _cache_tables(self) -> None:
        # nn.Module attribute lookup of buffers costs ~1 µs each; a step needs three of them.
        self.__dict__["_tables"] = (self.next_state_table, self.terminal_table, self.onehot_table)

    def _write_state(self, tensordict: TensorDictBase, omega: torch.Tensor) -> None:
        tensordict.set(self.tensor_keys.automaton_state, omega)
        if self.onehot:
            onehot = self.__dict__["_tables"][2].index_select(0, omega.reshape(-1))
            tensordict.set(self.tensor_keys.automaton_onehot, onehot.view(*omega.shape, self.num_states))

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        keys = self.tensor_keys
        batch_shape = tensordict_reset.batch_size
        omega = torch.zeros(batch_shape, dtype=torch.long, device=self.next_state_table.device)
        reset = tensordict.get(_reset_key(keys.done), None) if tensordict is not None else None
        previous = tensordict.get(keys.automaton_state, None) if tensordict is not None else None
        if reset is not None and previous is not None:
            omega = torch.where(_as_batch(reset, batch_shape), omega, previous)
        self._write_state(tensordict_reset, omega)
        return tensordict_reset

    def _reset_on_native_autoreset(self, tensordict: TensorDictBase,
                                   tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._reset(tensordict, tensordict_reset)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        keys = self.tensor_keys
        next_states, terminals, _ = self.__dict__["_tables"]
        omega = tensordict.get(keys.automaton_state, None)
        if omega is None:
            raise ValueError(f"the step's input has no {keys.automaton_state!r}: reset the env before "
                             "stepping it (the automaton state is carried from the reset)")
        sigma = self._symbols(next_tensordict.get(keys.label, None), next_tensordict.batch_size)
        # One flat index ω·Σ + σ for all tables; index_select is the cheapest gather on CPU.
        index = torch.add(sigma, omega, alpha=self.num_symbols).reshape(-1)
        omega_next = next_states.index_select(0, index).view(omega.shape)
        terminal = terminals.index_select(0, index).view(omega.shape) if self.terminate else None
        stepped = tensordict.get("_step", None)
        if stepped is not None:
            # Rows a batched env skipped (partial steps) keep their automaton state.
            stepped = _as_batch(stepped, omega.shape)
            omega_next = torch.where(stepped, omega_next, omega)
            if terminal is not None:
                terminal = terminal & stepped
        self._write_state(next_tensordict, omega_next)
        if terminal is not None:
            for key in (keys.terminated, keys.done):
                flag = next_tensordict.get(key, None)
                if flag is None:
                    next_tensordict.set(key, terminal.unsqueeze(-1))
                else:
                    next_tensordict.set(key, flag | (terminal.view(flag.shape) if flag.numel() == terminal.numel()
                                                     else _like(terminal, flag)))
        return next_tensordict

    # ------------------------------------------------------------------ offline
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Relabel a stored trajectory batch in place (and return it).

        The time dimension is the batch dimension named ``"time"`` (as in TorchRL rollouts), else
        the last one. Reads ``("next", label)``, the starting ω from the first time step's root
        ``automaton_state`` if present (a collector batch that starts mid-episode) else the
        initial state, and ``("next", done)`` (absent: no episode boundary). A step whose
        done flag is set (by the env, or by the automaton when ``terminate``) ends an episode:
        the next step starts again from ω = 0, as the online env's reset would.

        Writes what the online transform writes: root and ``("next", ...)`` ``automaton_state``
        (and ``automaton_onehot``); with ``terminate``, the automaton's termination is OR-ed
        into ``("next", terminated/done)``. The reward is untouched: a
        :class:`~torchrl_automaton.transforms.ProductReward` called on the result (e.g. both in a
        ``Compose``) writes the product reward.

        Example:
            >>> import torch
            >>> from tensordict import TensorDict
            >>> from torchrl_automaton.automata import DFA
            >>> dfa = DFA.from_transitions(3, ("none", "a", "b"), {(0, 1): 1, (1, 2): 2}, accepting=[2])
            >>> from torchrl.envs import Compose
            >>> from torchrl_automaton.transforms import ProductReward
            >>> t = Compose(AutomatonTransform(dfa), ProductReward(dfa, 0.9, shaping=False))
            >>> data = TensorDict({"next": {"label": torch.tensor([[1, 0, 2, 1, 2]]),
            ...                             "reward": torch.zeros(1, 5, 1),
            ...                             "done": torch.zeros(1, 5, 1, dtype=torch.bool)}}, [1, 5])
            >>> out = t(data)
            >>> out["automaton_state"].tolist(), out["next", "automaton_state"].tolist()
            ([[0, 1, 1, 0, 1]], [[1, 1, 2, 1, 2]])
            >>> out["next", "reward"].squeeze(-1).tolist(), out["next", "done"].squeeze(-1).tolist()
            ([[0.0, 0.0, 1.0, 0.0, 1.0]], [[False, False, True, False, True]])
        """
        keys = self.tensor_keys
        if not isinstance(tensordict, TensorDictBase):
            raise TypeError(f"expected a TensorDict trajectory batch, got {type(tensordict).__name__}")
        if tensordict.batch_dims == 0:
            raise ValueError("offline relabelling needs a trajectory batch [..., T] with a time dimension, "
                             "got a tensordict with batch_size []")
        nxt = tensordict.get("next", None)
        if nxt is None:
            raise ValueError("offline relabelling needs the ('next', ...) entries of a trajectory")
        batch_shape = tensordict.batch_size
        names = list(tensordict.names)
        time_dim = names.index("time") if "time" in names else tensordict.batch_dims - 1
        horizon = batch_shape[time_dim]

        def time_last(x: torch.Tensor) -> torch.Tensor:
            return x.movedim(time_dim, -1)

        sigma = time_last(self._symbols(nxt.get(keys.label, None), batch_shape))
        done = nxt.get(keys.done, None)
        done = (time_last(_as_batch(done, batch_shape)) if done is not None
                else torch.zeros_like(sigma, dtype=torch.bool))
        device = self.next_state_table.device
        sigma, done = sigma.to(device), done.to(device)
        start = tensordict.get(keys.automaton_state, None)
        omega = (time_last(start.to(device))[..., 0].long() if start is not None
                 else torch.zeros(sigma.shape[:-1], dtype=torch.long, device=device))
        before, index = [], []
        for t in range(horizon):
            before.append(omega)
            flat = omega * self.num_symbols + sigma[..., t]
            index.append(flat)
            ended = done[..., t] | self.terminal_table[flat] if self.terminate else done[..., t]
            omega = torch.where(ended, 0, self.next_state_table[flat])
        index = torch.stack(index, -1).movedim(-1, time_dim) if horizon else sigma.movedim(-1, time_dim)
        omega_before = torch.stack(before, -1).movedim(-1, time_dim) if horizon else index.clone()
        self._write_state(tensordict, omega_before)
        self._write_state(nxt, self.next_state_table[index])
        if self.terminate:
            terminal = self.terminal_table[index]
            for key in (keys.terminated, keys.done):
                flag = nxt.get(key, None)
                nxt.set(key, terminal.unsqueeze(-1) if flag is None else flag | _like(terminal, flag))
        return tensordict

    # ------------------------------------------------------------------ specs
    def _check_label_spec(self, observation_spec: Composite) -> None:
        key = self.tensor_keys.label
        if key not in observation_spec.keys(True, True):
            raise ValueError(f"label entry {key!r} is not in the env's observation spec (keys: "
                             f"{sorted(map(str, observation_spec.keys(True, True)))}); add a "
                             "LabelingTransform before the AutomatonTransform or set label_key")
        names = self._label_names()
        if names is not None and tuple(names) != self.dfa.alphabet:
            hint = (" (the same names in another order: use dfa.relabel(env.alphabet))"
                    if sorted(names) == sorted(self.dfa.alphabet) else "")
            raise ValueError(f"label {key!r} names the symbols {tuple(names)} but the DFA's alphabet is "
                             f"{self.dfa.alphabet}; symbols are matched by name{hint}")
        spec = observation_spec[key]
        n = getattr(getattr(spec, "space", None), "n", None)
        if isinstance(spec, OneHot) and n != self.num_symbols:
            raise ValueError(f"label {key!r} is one-hot over {n} symbols but the DFA alphabet has "
                             f"{self.num_symbols} {self.dfa.alphabet}")
        if isinstance(spec, Categorical) and not isinstance(spec, OneHot) and n is not None and n > self.num_symbols:
            raise ValueError(f"label {key!r} takes {n} values but the DFA alphabet has only "
                             f"{self.num_symbols} {self.dfa.alphabet}")

    def _label_names(self) -> tuple[str, ...] | None:
        """The symbol names of whatever writes the label before this transform, where it says:
        the nearest earlier transform that writes the label key and has an ``alphabet`` attribute
        (a :class:`LabelingTransform`; ``None`` there is an unnamed labeller, matched by
        position), else the base env's ``alphabet``."""
        parent = self.parent
        if parent is None:
            return None
        transform = getattr(parent, "transform", None)
        earlier = list(getattr(transform, "transforms", [transform] if transform is not None else []))
        for other in reversed(earlier):
            writes_label = self.tensor_keys.label in getattr(other, "out_keys", ())
            if writes_label and hasattr(other, "alphabet"):
                return None if other.alphabet is None else tuple(other.alphabet)
        base = getattr(parent, "base_env", parent)
        # getattr_static: batched envs forward unknown attributes to their workers (SerialEnv's
        # __getattr__ recurses before they exist).
        names = inspect.getattr_static(base, "alphabet", None)
        if isinstance(names, property):
            names = getattr(base, "alphabet")
        return tuple(names) if isinstance(names, (tuple, list)) else None

    def _state_spec(self, shape: torch.Size, device) -> Categorical:
        return Categorical(self.num_states, shape=shape, dtype=torch.long, device=device)

    def transform_output_spec(self, output_spec: Composite) -> Composite:
        keys = self.tensor_keys
        output_spec = output_spec.clone()
        observation_spec = output_spec["full_observation_spec"]
        self._check_label_spec(observation_spec)
        if self.terminate:
            done_spec = output_spec["full_done_spec"]
            if keys.done not in done_spec.keys(True, True):
                raise ValueError(f"terminate sets {keys.done!r} but the env's done spec has "
                                 f"{list(done_spec.keys(True, True))}")
            if keys.terminated not in done_spec.keys(True, True):
                done_spec[keys.terminated] = done_spec[keys.done].clone()
        return super().transform_output_spec(output_spec)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        keys = self.tensor_keys
        shape, device = observation_spec.shape, observation_spec.device
        observation_spec[keys.automaton_state] = self._state_spec(shape, device)
        if self.onehot:
            observation_spec[keys.automaton_onehot] = OneHot(self.num_states, shape=(*shape, self.num_states),
                                                             dtype=torch.float32, device=device)
        return observation_spec

    def transform_input_spec(self, input_spec: Composite) -> Composite:
        input_spec = input_spec.clone()
        state_spec = input_spec.get("full_state_spec", None)
        if state_spec is None:
            state_spec = Composite(shape=input_spec.shape, device=input_spec.device)
        state_spec[self.tensor_keys.automaton_state] = self._state_spec(state_spec.shape, state_spec.device)
        input_spec["full_state_spec"] = state_spec
        return input_spec

    def __repr__(self) -> str:
        options = [f"states={self.num_states}", f"alphabet={self.dfa.alphabet}", f"terminate={self.terminate}"]
        return f"{type(self).__name__}({', '.join(options)})"
