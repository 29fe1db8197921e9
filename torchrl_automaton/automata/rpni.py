"""RPNI (Oncina & García, 1992) for three-output automata, in red-blue form (Lang, 1998).

The prefix tree acceptor (PTA) of the samples is one flat list of ``Σ`` child slots per node
plus one output byte, so memory is linear in the number of PTA nodes (about ``8Σ + 30`` bytes
each; a list indexes about twice as fast as an ``array('i')``, which would need ``4Σ + 2``)
and nothing recurses. Merging folds the blue subtree into the red state with an
explicit stack and keeps an undo log, so a refused merge costs only the work it did. A blue
node is usually refused by most red states; the word that refuted one refutes the next ones
more often than not, so the last few conflict words (*witnesses*) are tried first, as walks
of a few dozen steps instead of a fold (the raw traces of ``benchmarks/rpni.py``: 69,506
refused folds and 11.5 M stack pops in all without; with, 65,755 refusals by a witness, 52
steps each on average, 3,751 refused folds and 1.5 M pops). This decides every merge as the
fold would (see :func:`_red_blue_python`), so the result does not change.

The numba backend builds the tree from flat arrays in compiled code (:func:`_flat_samples`,
:func:`_build_tree_arrays`: the same nodes in the same order as :class:`PrefixTree`, which
still checks and names any bad sample) and minimizes on lists instead of through four
:class:`DFA` constructions: on small samples these fixed costs were most of the time.

Determinism: every choice the algorithm makes (which blue node next, which red state first)
follows the shortlex order of access strings in the hypothesis, never insertion or hash order,
and the result is renumbered canonically. Permuting or duplicating samples gives the identical
DFA.
"""

from __future__ import annotations

from array import array
from itertools import chain
from operator import itemgetter
from typing import Iterable, Sequence

import numpy as np
import torch

from torchrl_automaton.automata.dfa import DFA, Output

try:  # the optional compiled merge loop (``pip install torchrl-automaton[fast]``)
    import numba
except ImportError:  # pragma: no cover - exercised where numba is absent
    numba = None

__all__ = ["BACKENDS", "rpni", "PrefixTree"]

#: the merge loops :func:`rpni` can run: ``"auto"`` is ``"numba"`` where numba is installed
BACKENDS: tuple[str, ...] = ("auto", "python", "numba")

UNKNOWN = -1
#: the largest alphabet :func:`rpni` takes: every prefix-tree node holds one slot per symbol
MAX_ALPHABET = 1 << 16
_OUTPUTS = frozenset(int(o) for o in Output)
_INT_ONLY = frozenset({int})
_LABEL_TYPES = frozenset({int, Output})


def _sequence(seq, index: int, alphabet_size: int | None) -> list[int]:
    kind = type(seq)
    if kind is list or kind is tuple:
        if not _INT_ONLY.issuperset(map(type, seq)):
            raise TypeError(f"sample {index}: sequence must hold ints, got {_show(seq)}")
    elif isinstance(seq, torch.Tensor):
        if seq.ndim != 1 or seq.is_floating_point() or seq.dtype == torch.bool:
            raise TypeError(f"sample {index}: sequence must be a 1-D integer tensor, got "
                            f"{seq.dtype} of shape {tuple(seq.shape)}")
        seq = seq.tolist()
    elif hasattr(seq, "dtype") and hasattr(seq, "tolist"):  # numpy arrays
        if seq.dtype.kind not in "iu" or seq.ndim != 1:
            raise TypeError(f"sample {index}: sequence must be a 1-D integer array, got {seq.dtype}")
        seq = seq.tolist()
    else:
        raise TypeError(f"sample {index}: sequence must be a list, tuple or tensor of ints, "
                        f"got {type(seq).__name__}")
    if seq:
        low, high = min(seq), max(seq)
        if low < 0 or (alphabet_size is not None and high >= alphabet_size):
            bound = "" if alphabet_size is None else f", {alphabet_size})"
            raise ValueError(f"sample {index}: symbols must lie in [0{bound or ', ∞)'}, "
                             f"got {low}..{high} in {_show(seq)}")
    return seq


def _pair(sample, index: int):
    if not isinstance(sample, (tuple, list)) or len(sample) != 2:
        raise TypeError(f"sample {index} must be a (sequence, label) pair, got {type(sample).__name__}")
    return sample


def _labels(label, index: int, length: int, seq) -> tuple[list[int] | None, int]:
    """Per-prefix outputs (or ``None``) and the output of the whole sequence."""
    if label is True or label is False:
        return None, int(Output.ACCEPT if label else Output.NEUTRAL)
    if isinstance(label, Output):
        return None, int(label)
    if isinstance(label, torch.Tensor):
        if label.ndim != 1 or label.is_floating_point() or label.dtype == torch.bool:
            raise TypeError(f"sample {index}: per-prefix labels must be a 1-D integer tensor")
        label = label.tolist()
    elif hasattr(label, "dtype") and hasattr(label, "tolist"):
        label = label.tolist()
    if not isinstance(label, (list, tuple)):
        raise TypeError(f"sample {index}: label must be a bool, an Output or {length + 1} per-prefix "
                        f"Outputs, got {type(label).__name__}")
    if len(label) != length + 1:
        raise ValueError(f"sample {index}: {len(label)} per-prefix labels for a sequence of length "
                         f"{length} (expected {length + 1}, empty prefix first): {_show(seq)}")
    if not _LABEL_TYPES.issuperset(map(type, label)) or not _OUTPUTS.issuperset(label):
        raise ValueError(f"sample {index}: per-prefix labels must be Output values 0/1/2, got {_show(label)}")
    return label, int(label[-1])


def _show(seq, limit: int = 12) -> str:
    seq = list(seq)
    # repr for anything but ints: this describes bad input too (string symbols, say).
    body = ", ".join(str(a) if type(a) is int else repr(a) for a in seq[:limit])
    return f"[{body}{', ...' if len(seq) > limit else ''}] (length {len(seq)})"


class PrefixTree:
    """The prefix tree of a labelled sample: node 0 is the empty prefix.

    ``child[n * Σ + a]`` is the child of node ``n`` on symbol ``a`` (``-1``: none) and
    ``output[n]`` its label (``-1``: unlabelled). Conflicting labels on one prefix raise
    ``ValueError`` naming the sequence.

    Example:
        >>> from torchrl_automaton.automata.rpni import PrefixTree
        >>> tree = PrefixTree([([1, 2], True), ([1], False)], alphabet_size=3)
        >>> tree.num_nodes
        3
    """

    def __init__(self, samples: Iterable, alphabet_size: int | None = None) -> None:
        if alphabet_size is not None and (type(alphabet_size) is not int or alphabet_size < 1):
            raise ValueError(f"alphabet_size must be a positive int, got {alphabet_size!r}")
        if alphabet_size is not None and alphabet_size > MAX_ALPHABET:
            raise ValueError(f"alphabet_size must be at most {MAX_ALPHABET:,} (every prefix-tree node holds one "
                             f"slot per symbol), got {alphabet_size:,}")
        samples = samples if isinstance(samples, (list, tuple)) else list(samples)
        if alphabet_size is None:
            # A first pass for the alphabet keeps nothing per sample, so memory stays the tree's.
            alphabet_size = 1
            for index, sample in enumerate(samples):
                seq = _sequence(_pair(sample, index)[0], index, None)
                if seq:
                    alphabet_size = max(alphabet_size, 1 + max(seq))
            if alphabet_size > MAX_ALPHABET:
                raise ValueError(f"symbols must be below {MAX_ALPHABET:,} (every prefix-tree node holds one slot "
                                 f"per symbol), got symbol {alphabet_size - 1:,}")
        self.alphabet_size = size = alphabet_size
        empty_row = [-1] * size
        child = list(empty_row)
        output = array("b", [UNKNOWN])
        label = self._label
        for index, sample in enumerate(samples):
            seq, raw_label = _pair(sample, index)
            seq = _sequence(seq, index, size)
            prefix_labels, final = _labels(raw_label, index, len(seq), seq)
            node = 0
            if prefix_labels is None:
                for symbol in seq:
                    slot = node * size + symbol
                    node = child[slot]
                    if node < 0:
                        node = child[slot] = len(output)
                        child.extend(empty_row)
                        output.append(UNKNOWN)
            else:
                for depth, symbol in enumerate(seq):
                    value = prefix_labels[depth]
                    if output[node] != value:
                        label(output, node, value, index, seq, depth)
                    slot = node * size + symbol
                    node = child[slot]
                    if node < 0:
                        node = child[slot] = len(output)
                        child.extend(empty_row)
                        output.append(UNKNOWN)
            if output[node] != final:
                label(output, node, final, index, seq, len(seq))
        self.child = child
        self.output = output

    @staticmethod
    def _label(output: array, node: int, value: int, index: int, seq: list[int], depth: int) -> None:
        known = output[node]
        if known == UNKNOWN:
            output[node] = value
        elif known != value:
            raise ValueError(f"conflicting labels for prefix {_show(seq[:depth])}: {Output(known).name} and "
                             f"{Output(value).name} (sample {index})")

    @property
    def num_nodes(self) -> int:
        return len(self.output)


_SEQUENCE_TYPES = frozenset({list, tuple})
_first, _second = itemgetter(0), itemgetter(1)
_WHOLE_LABEL_TYPES = frozenset({bool, Output})


def _flat_samples(samples: list | tuple, alphabet_size: int | None):
    """The samples as flat arrays for :func:`_build_tree_arrays`, or ``None`` where any of them
    is not the common case (lists or tuples of ints; bool/Output labels for all, or per-prefix
    lists for all) or is invalid: then :class:`PrefixTree` checks them one by one and names the
    bad one. Every check here is a C-level pass over the samples or the symbols, and the arrays
    take 1 byte a symbol (8 where Σ > 256) and 5 a sample.

    Returns ``(symbols uint8/int64, lengths int32, finals int8, prefix_labels int8,
    alphabet_size)``; ``prefix_labels`` holds ``len + 1`` outputs per sample (empty where the
    labels are whole-string).
    """
    count = len(samples)
    if count == 0 or not _SEQUENCE_TYPES.issuperset(map(type, samples)) or set(map(len, samples)) != {2}:
        return None
    if alphabet_size is not None and (type(alphabet_size) is not int or not 1 <= alphabet_size <= MAX_ALPHABET):
        return None
    if not _SEQUENCE_TYPES.issuperset(map(type, map(_first, samples))):
        return None
    lengths = np.fromiter(map(len, map(_first, samples)), np.int32, count)
    total = int(lengths.sum(dtype=np.int64))
    try:  # one byte a symbol where they fit (bytes() refuses anything outside [0, 256))
        symbols = _packed(samples, _first, total, _INT_ONLY, None)
    except ValueError:
        try:
            symbols = _packed(samples, _first, total, _INT_ONLY, np.int64)
        except OverflowError:
            return None
    if symbols is None:
        return None
    size = 1 if alphabet_size is None else alphabet_size
    if total:
        if int(symbols.min()) < 0:
            return None
        high = int(symbols.max())
        if alphabet_size is None:
            size = max(1, high + 1)
            if size > MAX_ALPHABET:
                return None
        elif high >= alphabet_size:
            return None
    label_types = set(map(type, map(_second, samples)))
    if _WHOLE_LABEL_TYPES.issuperset(label_types):
        # False, True, an Output: 0, 1, its value
        finals = np.frombuffer(bytes(map(_second, samples)), np.int8)
        prefix = np.empty(0, np.int8)
    elif _SEQUENCE_TYPES.issuperset(label_types):
        if not np.array_equal(np.fromiter(map(len, map(_second, samples)), np.int32, count), lengths + 1):
            return None
        prefix = _packed(samples, _second, total + count, _LABEL_TYPES, None, _OUTPUTS)
        if prefix is None:
            return None
        finals = np.empty(0, np.int8)
        prefix = prefix.view(np.int8)
    else:
        return None
    return symbols, lengths, finals, prefix, size


def _packed(samples, part, total: int, types: frozenset, dtype, values: frozenset | None = None,
            chunk: int = 1024):
    """The items of ``part(sample)`` for all samples, concatenated (``total`` of them):
    ``uint8`` (``dtype=None``; ``bytes()`` raises ``ValueError`` on an item outside
    ``[0, 256)``) or ``dtype``; ``None`` where an item's type is not in ``types`` or, given
    ``values``, an item is not in ``values``. Packed ``chunk`` samples at a time, so that the
    list of items (8 bytes each) never exists whole."""
    packed = np.empty(total, np.uint8 if dtype is None else dtype)
    position = 0
    for start in range(0, len(samples), chunk):
        flat = list(chain.from_iterable(map(part, samples[start:start + chunk])))
        if not types.issuperset(map(type, flat)) or (values is not None and not values.issuperset(flat)):
            return None
        end = position + len(flat)
        packed[position:end] = np.frombuffer(bytes(flat), np.uint8) if dtype is None else flat
        position = end
    return packed


def _label_node(output, node, value) -> bool:
    """Give prefix-tree ``node`` the output ``value``; ``False`` if it already holds another."""
    known = output[node]
    if known != value:
        if known != UNKNOWN:
            return False
        output[node] = value
    return True


def _build_tree_arrays(symbols, lengths, finals, prefix, size, child, output, state):
    """:class:`PrefixTree` over the flat samples of :func:`_flat_samples`, compiled by numba.

    The same nodes in the same order (samples in order, a node created when first reached),
    into int32 ``child [capacity · Σ]`` and int8 ``output [capacity]`` (filled with -1), which
    the caller allocates (so that ``tracemalloc`` sees them). ``state`` (int64: sample, depth,
    node, nodes, position, label position) says where to resume. Returns 0 when done (``state[3]``
    nodes), 1 when the arrays are full (grow them and call again), 2 when the labels of sample
    ``state[0]`` conflict (the caller reruns :class:`PrefixTree` for the message).
    """
    count = lengths.shape[0]
    capacity = output.shape[0]
    per_prefix = prefix.shape[0] > 0
    index, depth, node, nodes, position, labelled = state[0], state[1], state[2], state[3], state[4], state[5]
    while index < count:
        length = lengths[index]
        while depth < length:
            # (again after a resume: then it changes nothing)
            if per_prefix and not _label_node(output, node, prefix[labelled + depth]):
                state[0] = index
                return 2
            slot = node * size + symbols[position + depth]
            c = child[slot]
            if c < 0:
                if nodes == capacity:
                    state[0], state[1], state[2], state[3], state[4], state[5] = (
                        index, depth, node, nodes, position, labelled)
                    return 1
                c = nodes
                child[slot] = c
                nodes += 1
            node = c
            depth += 1
        if not _label_node(output, node, prefix[labelled + length] if per_prefix else finals[index]):
            state[0] = index
            return 2
        position += length
        labelled += length + 1
        index += 1
        depth = 0
        node = 0
    state[3] = nodes
    return 0


def _compiled_tree(symbols, lengths, finals, prefix, size: int, capacity: int = 1024):
    """The prefix tree by :func:`_build_tree_arrays`, from ``capacity`` nodes grown by half
    (in place where the allocator can) and cut to size: ``(child, output, bad)``, ``bad`` the
    first sample whose labels conflict (``-1``: none; then no arrays)."""
    bound = symbols.shape[0] + 1  # at most one node per symbol, plus the root
    capacity = min(bound, capacity)
    child = np.full(capacity * size, -1, np.int32)
    output = np.full(capacity, UNKNOWN, np.int8)
    state = np.array([0, 0, 0, 1, 0, 0], np.int64)
    while True:
        status = _build_tree_compiled(symbols, lengths, finals, prefix, size, child, output, state)
        if status == 2:
            return None, None, int(state[0])
        if status == 0:
            break
        old, capacity = capacity, min(capacity + capacity // 2 + 1, bound)
        child.resize(capacity * size, refcheck=False)
        child[old * size:] = -1
        output.resize(capacity, refcheck=False)
        output[old:] = UNKNOWN
    nodes = int(state[3])
    child.resize(nodes * size, refcheck=False)
    output.resize(nodes, refcheck=False)
    return child, output, -1


def _int32_array(values: list[int], chunk: int = 1 << 16) -> np.ndarray:
    """The list as int32 (4 bytes a slot instead of an 8-byte pointer plus an int object),
    emptied from its end chunk by chunk as it is copied, so that the list and the array never
    both exist whole (the peak stays the list's, under 100 bytes per prefix-tree node)."""
    chunks = []
    end = len(values)
    while end > 0:
        start = max(0, end - chunk)
        chunks.append(np.array(values[start:end], dtype=np.int32))
        del values[start:end]
        end = start
    return np.concatenate(chunks[::-1]) if chunks else np.empty(0, np.int32)


def _grow(buffer: np.ndarray, used: int) -> np.ndarray:
    bigger = np.empty(2 * buffer.shape[0] + 16, buffer.dtype)
    bigger[:used] = buffer[:used]
    return bigger


#: refuted merges of one blue node whose conflict words :func:`rpni`'s loops keep, to try first
WITNESSES = 4


def _grow_rows(buffer: np.ndarray, length: int) -> np.ndarray:
    bigger = np.empty((buffer.shape[0], max(2 * buffer.shape[1], length)), buffer.dtype)
    bigger[:, :buffer.shape[1]] = buffer
    return bigger


def _red_blue_arrays(child: np.ndarray, output: np.ndarray, size: int, red: np.ndarray,
                     is_red: np.ndarray) -> np.ndarray:
    """The red-blue loop of :func:`_red_blue_python` over NumPy arrays, compiled by numba.

    The same steps in the same order (blue slots, red states, witnesses first, the fold's LIFO
    stack, children in symbol order, undo on conflict), so the merges and hence the DFA are
    identical; only the containers differ: ``child`` int32 ``[nodes · Σ]`` and ``output`` int8
    ``[nodes]``, changed in place; ``red`` int32 ``[nodes]`` and ``is_red`` bool ``[nodes]``
    (zeros) are work space from the caller (so that ``tracemalloc`` sees them). Returns the red
    nodes in order (a view of ``red``).
    """
    red[0] = 0
    num_red = 1
    is_red[0] = True
    stack_q = np.empty(1024, np.int64)
    stack_n = np.empty(1024, np.int64)
    stack_at = np.empty(1024, np.int64)  # depth · Σ + symbol of the pair, for the conflict word
    path = np.empty(1024, np.int32)
    changed_slots = np.empty(1024, np.int64)
    changed_outputs = np.empty(1024, np.int64)
    row = np.empty(size, child.dtype)
    words = np.empty((WITNESSES, 64), np.int32)
    word_length = np.zeros(WITNESSES, np.int64)
    word_output = np.zeros(WITNESSES, np.int64)
    recent = np.arange(WITNESSES)  # witness slots, most recently useful first
    resolved = 0
    while True:
        slots = num_red * size
        while resolved < slots:
            c = child[red[resolved // size] * size + resolved % size]
            if c < 0 or not is_red[c]:
                break
            resolved += 1
        position = resolved
        while position < slots:
            c = child[red[position // size] * size + position % size]
            if c >= 0 and not is_red[c]:
                break
            position += 1
        if position == slots:
            break
        blue_slot = red[position // size] * size + position % size
        blue = child[blue_slot]
        merged = False
        num_words = 0
        for i in range(num_red):
            r = red[i]
            child[blue_slot] = r
            # witnesses(r), as in _red_blue_python
            refuted = False
            for j in range(num_words):
                w = recent[j]
                q = r
                for k in range(word_length[w]):
                    q = child[q * size + words[w, k]]
                    if q < 0:
                        break
                if q >= 0 and output[q] != UNKNOWN and output[q] != word_output[w]:
                    for k in range(j, 0, -1):
                        recent[k] = recent[k - 1]
                    recent[0] = w
                    refuted = True
                    break
            if refuted:
                continue
            # fold(r, blue), as in _red_blue_python
            num_slots = num_outputs = 0
            stack_q[0], stack_n[0], stack_at[0] = r, blue, 0
            top = 1
            ok = True
            while top > 0:
                top -= 1
                q, n, at = stack_q[top], stack_n[top], stack_at[top]
                depth = at // size
                if depth > 0:
                    if depth > path.shape[0]:
                        path = _grow(path, path.shape[0])
                    path[depth - 1] = at % size
                out_n = output[n]
                if out_n != UNKNOWN:
                    out_q = output[q]
                    if out_q == UNKNOWN:
                        output[q] = out_n
                        if num_outputs == changed_outputs.shape[0]:
                            changed_outputs = _grow(changed_outputs, num_outputs)
                        changed_outputs[num_outputs] = q
                        num_outputs += 1
                    elif out_q != out_n:
                        for k in range(num_slots):
                            child[changed_slots[k]] = -1
                        for k in range(num_outputs):
                            output[changed_outputs[k]] = UNKNOWN
                        ok = False
                        # keep the conflict word where it leads from blue to n in the tree
                        x = blue
                        for k in range(depth):
                            x = child[x * size + path[k]]
                            if x < 0:
                                break
                        if x >= 0 and output[x] == out_n:
                            if num_words < WITNESSES:
                                num_words += 1
                            w = recent[num_words - 1]
                            for k in range(num_words - 1, 0, -1):
                                recent[k] = recent[k - 1]
                            recent[0] = w
                            if depth > words.shape[1]:
                                words = _grow_rows(words, depth)
                            words[w, :depth] = path[:depth]
                            word_length[w] = depth
                            word_output[w] = out_n
                        break
                base_n = n * size
                if q == n:  # the Python loop reads a copy of n's row, which it may overwrite
                    for k in range(size):
                        row[k] = child[base_n + k]
                slot = q * size
                at = (depth + 1) * size
                for k in range(size):
                    c = row[k] if q == n else child[base_n + k]
                    if c >= 0:
                        t = child[slot]
                        if t < 0:
                            child[slot] = c
                            if num_slots == changed_slots.shape[0]:
                                changed_slots = _grow(changed_slots, num_slots)
                            changed_slots[num_slots] = slot
                            num_slots += 1
                        else:
                            if top == stack_q.shape[0]:
                                stack_q = _grow(stack_q, top)
                                stack_n = _grow(stack_n, top)
                                stack_at = _grow(stack_at, top)
                            stack_q[top], stack_n[top], stack_at[top] = t, c, at + k
                            top += 1
                    slot += 1
            if ok:
                merged = True
                break
        if not merged:
            child[blue_slot] = blue
            red[num_red] = blue
            num_red += 1
            is_red[blue] = True
    return red[:num_red]


if numba is not None:
    _label_node = numba.njit(cache=True)(_label_node)
    _grow = numba.njit(cache=True)(_grow)
    _grow_rows = numba.njit(cache=True)(_grow_rows)
    _red_blue_compiled = numba.njit(cache=True)(_red_blue_arrays)
    _build_tree_compiled = numba.njit(cache=True)(_build_tree_arrays)


def _red_blue_python(child: list[int], output: array, size: int) -> list[int]:
    """Red-blue state merging on the prefix tree, in place; returns the red nodes in order.

    A merge is refused when folding the blue subtree into the red state meets two different
    outputs. Before folding, the loop tries the conflict words of this blue node's last
    refused merges (its *witnesses*): a word ``w`` that leads from the blue node to an output
    and from the red state, in the hypothesis, to a different one is a conflict the fold would
    meet too (it pairs the nodes along ``w`` through transitions that exist before it starts),
    so the merge is refused without folding. Either way the merge is refused exactly when the
    fold fails, and a merge that is made is the fold's: the result is the plain algorithm's.
    """
    red = [0]
    is_red = bytearray(len(output))
    is_red[0] = 1
    changed_slots: list[int] = []
    changed_outputs: list[int] = []
    path: list[int] = []  # path[d - 1]: the symbol into the node the fold reached at depth d
    witnesses: list[tuple[list[int], int]] = []  # (word from the blue node, its output), recent first

    def fold(target: int, source: int, child=child, output=output, size=size,
             changed_slots=changed_slots, changed_outputs=changed_outputs, path=path) -> bool:
        """Fold the subtree at ``source`` into ``target``; on conflict undo, keep the conflict
        word among the witnesses and return False."""
        stack = [(target, source, 0, 0)]
        pop, push = stack.pop, stack.append
        while stack:
            q, n, depth, symbol = pop()
            if depth:
                if depth > len(path):
                    path.append(symbol)
                else:
                    path[depth - 1] = symbol
            out_n = output[n]
            if out_n != UNKNOWN:
                out_q = output[q]
                if out_q == UNKNOWN:
                    output[q] = out_n
                    changed_outputs.append(q)
                elif out_q != out_n:
                    for slot in changed_slots:
                        child[slot] = -1
                    for node in changed_outputs:
                        output[node] = UNKNOWN
                    # keep the conflict word where it leads from the blue node to n in the tree
                    word = path[:depth]
                    node = source
                    for symbol in word:
                        node = child[node * size + symbol]
                        if node < 0:
                            break
                    if node >= 0 and output[node] == out_n:
                        witnesses.insert(0, (word, out_n))
                        del witnesses[WITNESSES:]
                    return False
            base_n = n * size
            slot = q * size
            depth += 1
            for symbol, c in enumerate(child[base_n:base_n + size]):
                if c >= 0:
                    t = child[slot]
                    if t < 0:
                        child[slot] = c
                        changed_slots.append(slot)
                    else:
                        push((t, c, depth, symbol))
                slot += 1
        return True

    def refuted(target: int) -> bool:
        """Does a witness lead from ``target`` to another output than from the blue node?"""
        for index, (word, out) in enumerate(witnesses):
            q = target
            for symbol in word:
                q = child[q * size + symbol]
                if q < 0:
                    break
            else:
                out_q = output[q]
                if out_q != UNKNOWN and out_q != out:
                    witnesses.insert(0, witnesses.pop(index))
                    return True
        return False

    # Blue nodes are taken in the shortlex order of their access strings in the hypothesis:
    # (index of the red parent, symbol). Red states are numbered in that same order. A slot
    # that points to a red state stays so, hence ``resolved``: every slot before it does. An
    # empty slot can still receive a subtree from a later fold, so the search restarts there.
    resolved = 0
    while True:
        slots = len(red) * size
        while resolved < slots:
            c = child[red[resolved // size] * size + resolved % size]
            if c < 0 or not is_red[c]:
                break
            resolved += 1
        position = resolved
        while position < slots:
            c = child[red[position // size] * size + position % size]
            if c >= 0 and not is_red[c]:
                break
            position += 1
        if position == slots:
            break
        blue_slot = red[position // size] * size + position % size
        blue = child[blue_slot]
        witnesses.clear()
        for r in red:
            child[blue_slot] = r
            if witnesses and refuted(r):
                continue
            changed_slots.clear()
            changed_outputs.clear()
            if fold(r, blue):
                break
        else:
            child[blue_slot] = blue
            red.append(blue)
            is_red[blue] = 1
    return red


def rpni(
    samples: Iterable[tuple[Sequence[int] | torch.Tensor, object]],
    alphabet_size: int | None = None,
    alphabet: Sequence[str] | None = None,
    *,
    backend: str = "auto",
) -> DFA:
    """Learn a minimal DFA consistent with labelled sequences (red-blue RPNI).

    Args:
        samples: ``(sequence, label)`` pairs. ``sequence`` holds ints in ``[0, alphabet_size)``
            (taken literally: symbol 0 is an ordinary symbol here). ``label`` is a ``bool`` or an
            :class:`Output` for the whole sequence (``False`` means ``NEUTRAL``), or
            ``len(sequence) + 1`` Outputs, one per prefix, empty prefix first.
        alphabet_size: number of symbols; by default one more than the largest symbol seen.
        alphabet: optional symbol names for the result.
        backend: the merge loop: ``"python"`` (pure Python), ``"numba"`` (the same loop
            compiled, and the prefix tree built in compiled code: 3–5× faster; needs the
            ``fast`` extra) or ``"auto"`` (numba where installed). Both give the identical
            DFA (tested).

    Prefixes nobody labelled come out ``NEUTRAL``; transitions the data never shows are
    self-loops. The caller's samples are never modified.

    Example:
        >>> from torchrl_automaton.automata import Output, rpni
        >>> N, A, D = Output.NEUTRAL, Output.ACCEPT, Output.DEAD
        >>> samples = [([1, 2], [N, N, A]), ([2], [N, D]), ([1, 1, 2], [N, N, N, A])]
        >>> dfa = rpni(samples, alphabet_size=3)
        >>> dfa.num_states, dfa.accepts([[1, 1, 1, 2]]).tolist()
        (4, [True])
    """
    use_numba = _use_numba(backend)
    samples = samples if isinstance(samples, (list, tuple)) else list(samples)
    if not use_numba:
        tree = PrefixTree(samples, alphabet_size)
        size = tree.alphabet_size
        _check_alphabet(alphabet, size)
        child, output = tree.child, tree.output
        red = _red_blue_python(child, output, size)
        rows = [child[node * size:(node + 1) * size] for node in red]
        index = {node: i for i, node in enumerate(red)}
        delta = torch.tensor([[index[c] if c >= 0 else i for c in row] for i, row in enumerate(rows)],
                             dtype=torch.long)
        outputs = torch.tensor([max(output[node], int(Output.NEUTRAL)) for node in red], dtype=torch.long)
        names = tuple(alphabet) if alphabet is not None else None
        dfa = DFA(delta, outputs == int(Output.ACCEPT), outputs == int(Output.DEAD), names)
        return dfa.minimize()
    child, output, size = tree_arrays(samples, alphabet_size)
    _check_alphabet(alphabet, size)
    nodes = output.shape[0]
    red = _red_blue_compiled(child, output, size, np.empty(nodes, np.int32), np.zeros(nodes, np.bool_))
    return red_dfa(child, output, size, red, alphabet)


def _use_numba(backend: str) -> bool:
    """Whether ``backend`` (one of :data:`BACKENDS`) runs the compiled loops here."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if backend == "numba" and numba is None:
        raise ValueError("backend='numba' needs numba (pip install torchrl-automaton[fast]); "
                         "backend='auto' falls back to the pure-Python loop")
    return backend != "python" and numba is not None


def tree_arrays(samples: list | tuple, alphabet_size: int | None) -> tuple[np.ndarray, np.ndarray, int]:
    """The prefix tree as int32 ``child [nodes · Σ]`` and int8 ``output [nodes]`` arrays, and Σ:
    built in compiled code from flat arrays where the samples allow (numba needed), else by
    :class:`PrefixTree` (which checks and names any bad sample)."""
    flat = _flat_samples(samples, alphabet_size) if numba is not None else None
    bad = -1
    if flat is not None:
        symbols, lengths, finals, prefix, size = flat
        child, output, bad = _compiled_tree(symbols, lengths, finals, prefix, size)
        del symbols, lengths, finals, prefix
        if bad < 0:
            return child, output, size
    tree = PrefixTree(samples, alphabet_size)  # names the bad sample (raises) where bad >= 0
    if bad >= 0:  # pragma: no cover - the two builders agree on conflicts (tested)
        raise AssertionError(f"the compiled prefix tree found a conflict at sample {bad} that "
                             "PrefixTree did not")
    size = tree.alphabet_size
    child = _int32_array(tree.child)
    output = np.frombuffer(tree.output, dtype=np.int8).copy()
    return child, output, size


def red_dfa(child: np.ndarray, output: np.ndarray, size: int, red: np.ndarray,
            alphabet: Sequence[str] | None) -> DFA:
    """The minimal DFA of a finished red-blue loop: the red nodes ``red`` (root first) of the
    merged tree ``child``/``output``, an empty slot a self-loop, an unlabelled state NEUTRAL."""
    # Every slot of a red state now holds a red state or nothing (a self-loop).
    rows = child.reshape(-1, size)[red].astype(np.int64)
    order = np.argsort(red)
    positions = order[np.searchsorted(red[order], np.maximum(rows, 0))]
    own = np.arange(red.shape[0], dtype=np.int64)[:, None]
    rows, outputs = _minimal_canonical(np.where(rows >= 0, positions, own).tolist(),
                                       np.maximum(output[red], int(Output.NEUTRAL)).tolist())
    outputs = torch.tensor(outputs, dtype=torch.long)
    names = tuple(alphabet) if alphabet is not None else None
    return DFA(torch.tensor(rows, dtype=torch.long), outputs == int(Output.ACCEPT),
               outputs == int(Output.DEAD), names)


def _minimal_canonical(delta: list[list[int]], outputs: list[int]) -> tuple[list[list[int]], list[int]]:
    """``DFA(delta, outputs).minimize()``'s tables, on lists (the DFA class's four constructions
    cost more than the whole merge loop on small samples). The minimal DFA is unique and every
    state here is reachable, so its canonical numbering is too.

    ``delta`` ``[Q][Σ]`` (a complete automaton, state 0 initial), ``outputs`` ``[Q]``.
    """
    block = outputs
    count = len(set(block))
    while True:  # Moore refinement: a state's block and its successors' blocks
        signatures: dict[tuple, int] = {}
        block = [signatures.setdefault((block[q], *[block[t] for t in row]), len(signatures))
                 for q, row in enumerate(delta)]
        if len(signatures) == count:
            break
        count = len(signatures)
    representative = [0] * count
    for q, b in enumerate(block):
        representative[b] = q
    order = {block[0]: 0}  # canonical: BFS from the start state, symbols in order
    queue = [block[0]]
    for b in queue:
        for t in delta[representative[b]]:
            target = block[t]
            if target not in order:
                order[target] = len(order)
                queue.append(target)
    rows = [[order[block[t]] for t in delta[representative[b]]] for b in queue]
    return rows, [outputs[representative[b]] for b in queue]


def _check_alphabet(alphabet, size: int) -> None:
    if alphabet is not None and len(alphabet) != size:
        raise ValueError(f"alphabet has {len(alphabet)} names but alphabet_size is {size}")
