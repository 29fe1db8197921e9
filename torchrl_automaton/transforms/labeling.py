"""A labelling function as a TorchRL transform: turn any env's observations into symbols.

This is what makes third-party environments (gymnasium through ``GymEnv``/``GymWrapper``)
usable with :class:`~torchrl_automaton.transforms.AutomatonTransform` and with trace learning.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey, unravel_key
from torchrl.data import Categorical, Composite
from torchrl.envs.transforms import Transform

__all__ = ["LabelingTransform"]


class LabelingTransform(Transform):
    """Write a symbol ``label`` (long ``[*B]``) computed by ``fn`` from the step's entries.

    ``fn(*tensors)`` receives the ``in_keys`` entries of the step's output (``"next"``), with
    the env's batch shape, and returns integer symbols ``[*B]`` (or ``[*B, 1]``) in
    ``[0, len(alphabet))``; index 0 means "nothing happened". It may read observations, the
    reward, ``done`` flags or info entries that ``GymEnv`` exposes. The reset writes label 0:
    no step, no event.

    With ``events=True`` the transform follows the project's event semantics (DESIGN.md,
    "Labels are events"): ``fn`` then describes the *region* the agent is in, and the label is
    that region's symbol only on the step that changes it (0 while it stays the same), so
    standing on a labelled cell emits its symbol once. The current region is kept under
    ``region_key`` (observation and state spec, so batched envs carry it); ``fn`` must then
    also work on the reset's output (its ``in_keys`` must be present there).

    Args:
        fn: callable from the ``in_keys`` tensors to integer symbols ``[*B]``.
        alphabet: the symbol names (index 0 first, usually ``"none"``), or their number. Names
            are matched by name against a DFA's (:class:`AutomatonTransform` refuses other
            names); a number names no symbols (``alphabet`` is then ``None``), and symbol ``i``
            is the DFA's symbol ``i``, matched by position (docs/transform.md, "Symbol names").
        in_keys: entries passed to ``fn``, in order (a str or tuple is one nested key, as in
            TorchRL). Defaults to ``["observation"]``.
        out_key: where the label is written. Defaults to ``"label"``.

    Keyword Args:
        events: emit a region's symbol only when it is entered (see above).
        region_key: where ``events`` keeps the current region. Defaults to ``"label_region"``.
        check: validate ``fn``'s output (dtype, shape, range); a bad one raises ``ValueError``.

    Example:
        >>> import torch
        >>> from torchrl.envs import GymEnv, TransformedEnv
        >>> from torchrl_automaton.transforms import LabelingTransform
        >>> # CliffWalking (4x12): symbol 1 whenever the agent stands on the top-left cell.
        >>> env = TransformedEnv(GymEnv("CliffWalking-v1"), LabelingTransform(
        ...     lambda obs: (obs.argmax(-1) == 0).long(), ("none", "corner"), events=True))
        >>> up, right = torch.tensor([1, 0, 0, 0]), torch.tensor([0, 1, 0, 0])
        >>> rollout = env.rollout(6, actions=torch.stack([up] * 4 + [right, right]))
        >>> rollout["next", "label"].tolist()  # up x3 reaches cell 0, up again bumps the wall
        [0, 0, 1, 0, 0, 0]
    """

    def __init__(
        self,
        fn: Callable[..., torch.Tensor],
        alphabet: Sequence[str] | int,
        in_keys: Sequence[NestedKey] | NestedKey | None = None,
        out_key: NestedKey = "label",
        *,
        events: bool = False,
        region_key: NestedKey = "label_region",
        check: bool = True,
    ) -> None:
        if not callable(fn):
            raise TypeError(f"fn must be callable (tensors → symbols), got {type(fn).__name__}")
        if isinstance(alphabet, bool) or not isinstance(alphabet, (int, Sequence)) or isinstance(alphabet, str):
            raise TypeError(f"alphabet must be a sequence of symbol names or their number, got {alphabet!r}")
        if isinstance(alphabet, int):
            if alphabet < 1:
                raise ValueError(f"alphabet must count at least one symbol, got {alphabet}")
            num_symbols, alphabet = alphabet, None
        else:
            alphabet = tuple(alphabet)
            if len(alphabet) < 1 or not all(isinstance(a, str) for a in alphabet):
                raise ValueError(f"alphabet must name at least one symbol with str names, got {alphabet!r}")
            num_symbols = len(alphabet)
        if in_keys is None:
            in_keys = ["observation"]
        elif isinstance(in_keys, (str, tuple)):
            # As in TorchRL: a str or a tuple is one (nested) key, a list holds several.
            in_keys = [in_keys]
        in_keys = [unravel_key(k) for k in in_keys]
        if not in_keys:
            raise ValueError("in_keys must name at least one entry for fn to read")
        out_key, region_key = unravel_key(out_key), unravel_key(region_key)
        super().__init__(in_keys=in_keys, out_keys=[out_key] + ([region_key] if events else []))
        self.fn = fn
        self.alphabet = alphabet
        self.num_symbols = num_symbols
        self.out_key = out_key
        self.events = bool(events)
        self.region_key = region_key
        self.check = bool(check)

    def _symbols(self, tensordict: TensorDictBase, where: str) -> torch.Tensor:
        inputs = []
        for key in self.in_keys:
            value = tensordict.get(key, None)
            if value is None:
                raise ValueError(f"LabelingTransform reads {key!r} but the {where} has no such entry "
                                 f"(entries: {sorted(map(str, tensordict.keys(True, True)))})")
            inputs.append(value)
        symbols = self.fn(*inputs)
        batch_shape = tensordict.batch_size
        if not isinstance(symbols, torch.Tensor):
            symbols = torch.as_tensor(symbols, device=tensordict.device)
        if self.check:
            if symbols.is_floating_point() or symbols.is_complex() or symbols.dtype == torch.bool:
                raise ValueError(f"fn must return integer symbols, got dtype {symbols.dtype}")
            if symbols.shape != batch_shape and symbols.shape != (*batch_shape, 1):
                raise ValueError(f"fn must return symbols of shape {tuple(batch_shape)} (the batch shape), "
                                 f"got {tuple(symbols.shape)}")
            if symbols.numel() and bool(((symbols < 0) | (symbols >= self.num_symbols)).any()):
                raise ValueError(f"fn returned symbols in [{int(symbols.min())}, {int(symbols.max())}], "
                                 f"expected [0, {self.num_symbols})" + (f" {self.alphabet}" if self.alphabet else ""))
        return symbols.reshape(batch_shape).long()

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        batch_shape = tensordict_reset.batch_size
        tensordict_reset.set(self.out_key, torch.zeros(batch_shape, dtype=torch.long, device=tensordict_reset.device))
        if self.events:
            tensordict_reset.set(self.region_key, self._symbols(tensordict_reset, "reset output"))
        return tensordict_reset

    def _reset_on_native_autoreset(self, tensordict: TensorDictBase,
                                   tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._reset(tensordict, tensordict_reset)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        symbols = self._symbols(next_tensordict, "step output")
        if self.events:
            region = tensordict.get(self.region_key, None)
            if region is None:
                raise ValueError(f"the step's input has no {self.region_key!r}: reset the env first")
            next_tensordict.set(self.region_key, symbols)
            symbols = torch.where(symbols != region, symbols, 0)
        next_tensordict.set(self.out_key, symbols)
        return next_tensordict

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Label a stored trajectory batch in place: ``("next", out_key)`` from ``("next", in_keys)``.

        With ``events`` the region before each step is computed from the root ``in_keys``
        (the observation before the step), which is exactly what the online transform kept.
        """
        nxt = tensordict.get("next", None)
        if nxt is None:
            raise ValueError("offline labelling needs the ('next', ...) entries of a trajectory")
        symbols = self._symbols(nxt, "trajectory's 'next'")
        if self.events:
            region = self._symbols(tensordict, "trajectory's root")
            tensordict.set(self.region_key, region)
            nxt.set(self.region_key, symbols)
            symbols = torch.where(symbols != region, symbols, 0)
        nxt.set(self.out_key, symbols)
        return tensordict

    def _spec(self, shape: torch.Size, device) -> Categorical:
        return Categorical(self.num_symbols, shape=shape, dtype=torch.long, device=device)

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        shape, device = observation_spec.shape, observation_spec.device
        observation_spec[self.out_key] = self._spec(shape, device)
        if self.events:
            observation_spec[self.region_key] = self._spec(shape, device)
        return observation_spec

    def transform_input_spec(self, input_spec: Composite) -> Composite:
        if not self.events:
            return input_spec
        input_spec = input_spec.clone()
        state_spec = input_spec.get("full_state_spec", None)
        if state_spec is None:
            state_spec = Composite(shape=input_spec.shape, device=input_spec.device)
        state_spec[self.region_key] = self._spec(state_spec.shape, state_spec.device)
        input_spec["full_state_spec"] = state_spec
        return input_spec

    def __repr__(self) -> str:
        return (f"{type(self).__name__}(in_keys={self.in_keys}, out_key={self.out_key!r}, "
                f"alphabet={self.alphabet or self.num_symbols}, events={self.events})")
