"""Evidence-driven state merging (EDSM; Lang, Pearlmutter & Price, 1998) in blue-fringe form,
for three-output automata: the same prefix tree, merge and compatibility rule as :func:`rpni`
(a merge is refused when it unites two different outputs: accept, dead and neutral are three
labels), but every step scores *all* red/blue pairs and makes the best merge instead of the
first compatible one in shortlex order.

A step: if some blue node is refused by every red state, the first such blue node (in the
order below) becomes red; otherwise the compatible pair whose fold unites the most labelled
prefixes with equal outputs (the *score*: accept, dead and neutral agreements alike) is merged,
ties going to the first blue node, then the first red state. Blue nodes are ordered by (index of
the red parent, symbol) and red states are numbered as they are promoted, as in :func:`rpni`;
node numbers never order anything, so the result does not depend on the order or repetition of
the samples.

A refusal stays a refusal (a later hypothesis is a quotient of this one, so the conflict is
still there), so every blue node remembers the red states that refused it (the first 256 of
them, as bits) and none of those is folded again; a promotion changes no fold's outcome, so the
scores of the pairs already folded are kept until the next merge. Once a blue node has a
compatible red state, the rest are folded only while the labelled nodes of its subtree (a
bound on any of its scores) exceed the best score so far.

Identification: on any sample that contains :func:`~torchrl_automaton.automata.samples.
characteristic_sample` of a minimal target (with per-prefix labels, so every kernel word's
output is known), the result is the target. While every merge so far was right and the red
states are shortlex access strings, every blue node is a kernel word, so the sample separates
it from every red state of another target state: the wrong merges are all refused and only
right ones can score, and the first blue node refused by every red state is the shortlex-least
access string of a new state. Hence the same red states as RPNI and only right merges, whatever
the scores. (Classic EDSM, which merges any pair rather than red/blue ones, has no such
guarantee; nor would a minimum-score threshold, which this learner does not use.) Tested on
random targets by hypothesis (``tests/test_edsm.py``).
"""

from __future__ import annotations

import types
from typing import Iterable, Sequence

import numpy as np
import torch

from torchrl_automaton.automata.dfa import DFA
from torchrl_automaton.automata.rpni import _check_alphabet, _use_numba, numba, red_dfa, tree_arrays

__all__ = ["edsm"]

UNKNOWN = -1
#: the red states whose refusal a blue node remembers: the bits of WORDS int64 words per node
WORDS = 4
REMEMBERED = 64 * WORDS


def _fold(child, output, size, target, source, stack_q, stack_n, changed_slots, changed_outputs, keep):
    """Fold the subtree at ``source`` into ``target`` (RPNI's fold: LIFO pairs, children in
    symbol order); the number of labelled pairs it united with equal outputs, or -1 on a
    conflict. Undone unless ``keep`` (a conflict is always undone)."""
    stack_q[0], stack_n[0] = target, source
    top, num_slots, num_outputs, score = 1, 0, 0, 0
    while top > 0:
        top -= 1
        q, n = stack_q[top], stack_n[top]
        out_n = output[n]
        if out_n != UNKNOWN:
            out_q = output[q]
            if out_q == UNKNOWN:
                output[q] = out_n
                changed_outputs[num_outputs] = q
                num_outputs += 1
            elif out_q != out_n:
                score = -1
                break
            else:
                score += 1
        if q == n:  # both walks are one node: nothing below it to unite
            continue
        base_n, slot = n * size, q * size
        for k in range(size):
            c = child[base_n + k]
            if c >= 0:
                t = child[slot + k]
                if t < 0:
                    child[slot + k] = c
                    changed_slots[num_slots] = slot + k
                    num_slots += 1
                else:
                    stack_q[top], stack_n[top] = t, c
                    top += 1
    if score < 0 or not keep:
        for k in range(num_slots):
            child[changed_slots[k]] = -1
        for k in range(num_outputs):
            output[changed_outputs[k]] = UNKNOWN
    return score


def _labelled(child, output, size, root, stack):
    """The labelled nodes below and at ``root`` (not red: its slots lead to tree nodes only), a
    bound on any fold's score of it, whose pairs each hold one of its nodes."""
    stack[0] = root
    top, count = 1, 0
    while top > 0:
        top -= 1
        n = stack[top]
        if output[n] != UNKNOWN:
            count += 1
        for k in range(n * size, (n + 1) * size):
            if child[k] >= 0:
                stack[top] = child[k]
                top += 1
    return count


def _edsm_loop(child, output, size, red, is_red, refused, stack_q, stack_n, changed_slots, changed_outputs):
    """The blue-fringe EDSM loop on the prefix tree, in place; returns the number of red
    states (``red[:count]``, in order). ``child``/``output`` as :func:`~torchrl_automaton.
    automata.rpni.tree_arrays` (or lists of them); the rest is work space of one entry per
    node (``refused``: WORDS per node; ``stack_*``: one more), zeros where read before written."""
    red[0] = 0
    is_red[0] = 1
    num_red = 1
    width = REMEMBERED
    # the score of (blue slot, red state), valid where its stamp is the number of merges made
    scores = np.zeros(16 * width, np.int64)
    stamps = np.full(16 * width, -1, np.int64)
    merges = 0
    while True:
        if num_red * size * width > scores.shape[0]:
            bigger = np.zeros(2 * num_red * size * width, np.int64)
            bigger[:scores.shape[0]] = scores
            scores = bigger
            later = np.full(scores.shape[0], -1, np.int64)
            later[:stamps.shape[0]] = stamps
            stamps = later
        best, best_slot, best_red, promote = -1, -1, -1, -1
        for position in range(num_red * size):
            slot = red[position // size] * size + position % size
            blue = child[slot]
            if blue < 0 or is_red[blue]:
                continue
            mergeable = False
            limit = -1  # _labelled of this blue node, once needed
            for j in range(num_red):
                if j < REMEMBERED and (refused[blue * WORDS + (j >> 6)] >> (j & 63)) & 1:
                    continue
                cached = j < REMEMBERED and stamps[position * width + j] == merges
                score = scores[position * width + j] if cached else -2
                if not cached:
                    if mergeable:  # only a better score matters now, and none can beat the bound
                        if limit < 0:
                            limit = _labelled(child, output, size, blue, stack_n)
                        if limit <= best:
                            break
                    child[slot] = red[j]
                    score = _fold(child, output, size, red[j], blue, stack_q, stack_n, changed_slots,
                                  changed_outputs, False)
                    child[slot] = blue
                    if j < REMEMBERED:
                        if score < 0:
                            refused[blue * WORDS + (j >> 6)] |= 1 << (j & 63)
                        else:
                            scores[position * width + j] = score
                            stamps[position * width + j] = merges
                if score >= 0:
                    mergeable = True
                    if score > best:
                        best, best_slot, best_red = score, slot, j
            if not mergeable:
                promote = blue
                break
        if promote >= 0:
            red[num_red] = promote
            is_red[promote] = 1
            num_red += 1
        elif best_slot >= 0:
            blue = child[best_slot]
            child[best_slot] = red[best_red]
            _fold(child, output, size, red[best_red], blue, stack_q, stack_n, changed_slots, changed_outputs, True)
            merges += 1  # the hypothesis changed: every kept score is stale
        else:
            return num_red


# The pure-Python loop calls the pure-Python helpers (a copy of the globals before numba rebinds
# their names; calling the compiled ones from Python converts every argument, list by list).
_edsm_python = types.FunctionType(_edsm_loop.__code__, dict(globals()), "_edsm_python")
if numba is not None:
    _fold = numba.njit(cache=True)(_fold)
    _labelled = numba.njit(cache=True)(_labelled)
    _edsm_compiled = numba.njit(cache=True)(_edsm_loop)


def edsm(
    samples: Iterable[tuple[Sequence[int] | torch.Tensor, object]],
    alphabet_size: int | None = None,
    alphabet: Sequence[str] | None = None,
    *,
    backend: str = "auto",
) -> DFA:
    """Learn a minimal DFA consistent with labelled sequences (blue-fringe EDSM).

    Takes what :func:`~torchrl_automaton.automata.rpni.rpni` takes (the same samples, checks
    and errors, ``alphabet_size``, ``alphabet``, ``backend``) and returns a DFA consistent with
    every labelled prefix; the module docstring says how it merges and on which samples it is
    exact. ``backend="numba"`` (or ``"auto"`` where numba is installed) runs the loop compiled;
    both give the identical DFA.

    Example:
        >>> from torchrl_automaton.automata import Output
        >>> from torchrl_automaton.automata.edsm import edsm
        >>> N, A, D = Output.NEUTRAL, Output.ACCEPT, Output.DEAD
        >>> samples = [([1, 2], [N, N, A]), ([2], [N, D]), ([1, 1, 2], [N, N, N, A])]
        >>> dfa = edsm(samples, alphabet_size=3)
        >>> dfa.accepts([[1, 2], [1, 1, 1, 2]]).tolist(), dfa.output([[2]]).tolist()
        ([True, True], [2])
    """
    compiled = _use_numba(backend)
    samples = samples if isinstance(samples, (list, tuple)) else list(samples)
    child, output, size = tree_arrays(samples, alphabet_size)
    _check_alphabet(alphabet, size)
    nodes = output.shape[0]
    work = (np.zeros(nodes, np.int32), np.zeros(nodes, np.bool_), np.zeros(nodes * WORDS, np.int64),
            *(np.zeros(nodes + 1, np.int64) for _ in range(4)))
    if compiled:
        num_red = _edsm_compiled(child, output, size, *work)
    else:  # lists index several times faster than arrays in pure Python
        as_lists = child.tolist(), output.tolist()
        lists = [w.tolist() for w in work]
        num_red = _edsm_python(*as_lists, size, *lists)
        child, output = np.asarray(as_lists[0], np.int32), np.asarray(as_lists[1], np.int8)
        work = (np.asarray(lists[0], np.int32),)
    return red_dfa(child, output, size, work[0][:num_red], alphabet)
