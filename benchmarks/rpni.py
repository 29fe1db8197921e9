"""RPNI: this project's implementation and AALpy 2.0's ``run_RPNI`` side by side.

    python benchmarks/rpni.py            # full table (a few minutes)
    python benchmarks/rpni.py --quick    # small sizes, for a smoke run

(a) Abbadingo-style sets: random target DFAs (8 states / alphabet 8, 32 states / alphabet 2),
    uniformly random strings labelled accept/reject as whole strings.
(b) RL-like traces: random-walk episodes of a Key→Chest→Sword→Shield→Dragon task with a death
    sink, most steps emitting symbol 0, every prefix labelled (neutral / accept / dead). Both
    learners get the same information: ours as one per-prefix-labelled sample per episode,
    AALpy (Moore mode) as one sample per distinct labelled prefix, its native format.
    "raw" keeps symbol 0 in the traces; "dropped 0" is what the pipeline feeds RPNI.

A second table puts this project's EDSM (``automata/edsm.py``) beside its RPNI on the same
sets, like with like: the default backends (numba where installed) and the pure-Python ones,
timed alike; both EDSM backends must give the identical DFA too.

"ours" runs the default backend (the prefix tree and the merge loop compiled by numba where
installed: the ``fast`` extra), "ours, Python" the pure-Python backend; both must give the identical DFA (the
script stops otherwise). numba compiles on the first call of a fresh install (its cache then
keeps it); that one-off cost is printed apart and not in the table.

Time is wall-clock of the learner call alone (inputs built beforehand), the best of up to 5
calls, as many as fit in 1 s, for every learner alike (AALpy on the raw traces: one call; its
first call includes importing AALpy, hence the repeats too). Peak memory is the
tracemalloc peak of a second, separate call (tracemalloc slows Python down, so it is not timed);
it sees the prefix tree and the per-node arrays, not numba's own work space (the fold's stacks).
Held-out accuracy: fraction of fresh strings (a) or fresh episodes' prefixes (b) whose output
the learned automaton predicts. Every random choice comes from --seed.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import io
import math
import platform
import random
import time
import tracemalloc

import torch

from torchrl_automaton.automata import DFA, Output, edsm, rpni
from torchrl_automaton.automata.rpni import numba
from torchrl_automaton.automata.samples import random_dfa

NONE, KEY, CHEST, SWORD, SHIELD, DRAGON = range(6)
ALPHABET = ("none", "key", "chest", "sword", "shield", "dragon")


def quest_dfa() -> DFA:
    """Key → chest → sword in order, shield any time; the dragon accepts only after all four."""
    transitions = {}
    # progress p in 0..3 (key, chest, sword collected in order) × shield bit; 8 = dead, 9 = accept
    def sid(p, s):
        return p * 2 + s
    for p in range(4):
        for s in range(2):
            q = sid(p, s)
            for symbol, nxt in ((KEY, 1), (CHEST, 2), (SWORD, 3)):
                if p == nxt - 1:
                    transitions[(q, symbol)] = sid(nxt, s)
            transitions[(q, SHIELD)] = sid(p, 1)
            transitions[(q, DRAGON)] = 9 if (p == 3 and s == 1) else 8
    return DFA.from_transitions(10, ALPHABET, transitions, accepting=[9], dead=[8]).canonical()


def quest_episodes(count: int, seed: int, event_rate: float = 0.08):
    """Random-walk episodes, lengths 50–300: each step emits 0 or, with ``event_rate``, one event
    (the dragon rarely). Returns (raw label sequences, per-prefix outputs)."""
    rng = random.Random(seed)
    dfa = quest_dfa()
    rows, outs = dfa.delta.tolist(), dfa.outputs.tolist()
    events = [KEY, CHEST, SWORD, SHIELD, DRAGON]
    weights = [0.27, 0.27, 0.27, 0.14, 0.05]
    episodes = []
    for _ in range(count):
        length = rng.randint(50, 300)
        state, seq, labels = 0, [], [outs[0]]
        for _ in range(length):
            symbol = rng.choices(events, weights)[0] if rng.random() < event_rate else NONE
            state = rows[state][symbol]
            seq.append(symbol)
            labels.append(outs[state])
            if outs[state] != Output.NEUTRAL:
                break
        episodes.append((seq, labels))
    return episodes


def drop_zero(episodes):
    out = []
    for seq, labels in episodes:
        keep = [i for i, s in enumerate(seq) if s != NONE]
        out.append(([seq[i] for i in keep], [labels[0]] + [labels[i + 1] for i in keep]))
    return out


def abbadingo(target: DFA, count: int, seed: int):
    rng = random.Random(seed)
    max_len = 2 * math.ceil(math.log2(max(2, target.num_states))) + 3
    strings = [[rng.randrange(target.alphabet_size) for _ in range(rng.randint(0, max_len))] for _ in range(count)]
    labels = target.accepts(strings).tolist() if strings else []
    return list(zip(strings, labels))


def aalpy_prefix_data(episodes):
    """AALpy's Moore data: one (prefix, output) per distinct labelled prefix."""
    seen = {}
    for seq, labels in episodes:
        for i, label in enumerate(labels):
            seen.setdefault(tuple(seq[:i]), int(label))
    return [[k, v] for k, v in seen.items()]


REPEATS, REPEAT_BUDGET = 5, 1.0


def timed(fn):
    """Best wall-clock of up to REPEATS calls, as many as fit in REPEAT_BUDGET seconds (at least
    one): a single call of a few milliseconds says more about the machine's load than the code."""
    best, spent, calls = math.inf, 0.0, 0
    while calls < REPEATS and (calls == 0 or spent < REPEAT_BUDGET):
        gc.collect()
        start = time.perf_counter()
        result = fn()
        seconds = time.perf_counter() - start
        best, spent, calls = min(best, seconds), spent + seconds, calls + 1
        del result
    return best


def measure(fn):
    seconds = timed(fn)
    gc.collect()
    tracemalloc.start()
    result = fn()
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return result, seconds, peak


def run_aalpy(data, kind):
    from aalpy.learning_algs import run_RPNI

    with contextlib.redirect_stdout(io.StringIO()):
        return run_RPNI([list(d) for d in data], automaton_type=kind, print_info=False)


def aalpy_predict(model, seq):
    model.reset_to_initial()
    out = model.current_state.output if hasattr(model.current_state, "output") else model.current_state.is_accepting
    for symbol in seq:
        nxt = model.current_state.transitions.get(symbol)
        if nxt is None:
            return None
        model.current_state = nxt
        out = nxt.output if hasattr(nxt, "output") else nxt.is_accepting
    return out


def pta_nodes(samples):
    from torchrl_automaton.automata import PrefixTree

    return PrefixTree(samples).num_nodes


def seconds(t: float) -> str:
    return f"{t:.2f}" if t >= 1 else f"{t:.4f}"


def row(name, ours, python_seconds, theirs, nodes):
    (ours_size, ours_acc, ours_t, ours_mem), (th_size, th_acc, th_t, th_mem) = ours, theirs
    print(f"| {name} | {nodes:,} | {seconds(ours_t)} | {seconds(python_seconds)} | {seconds(th_t)} | "
          f"**{th_t / ours_t:.1f}×** | "
          f"{th_t / python_seconds:.1f}× | {ours_mem / 2**20:.1f} ({ours_mem / nodes:.0f} B/node) | "
          f"{th_mem / 2**20:.1f} | {ours_size} / {th_size} | {ours_acc:.3f} / {th_acc:.3f} |", flush=True)


def same_dfa(a: DFA, b: DFA) -> bool:
    return (a.alphabet == b.alphabet and torch.equal(a.delta, b.delta) and torch.equal(a.accepting, b.accepting)
            and torch.equal(a.dead, b.dead))


def learn(samples, learner=rpni, **kwargs):
    """``learner`` with the default backend, and the pure-Python seconds; both DFAs must be equal."""
    dfa, seconds, memory = measure(lambda: learner(samples, **kwargs))
    python_seconds = timed(lambda: learner(samples, **kwargs, backend="python"))
    python = learner(samples, **kwargs, backend="python")
    if not same_dfa(dfa, python):
        raise AssertionError(f"the numba and the pure-Python loops of {learner.__name__} learned different DFAs")
    return dfa, seconds, memory, python_seconds


#: the EDSM table's rows, printed after the main table
EDSM_ROWS: list[str] = []


def edsm_row(name, samples, kwargs, rpni_result, accuracy, python=True):
    """EDSM on ``samples`` beside RPNI's ``(dfa, seconds, Python seconds)``; ``accuracy(dfa)``.
    ``python=False`` leaves out EDSM's pure-Python backend (minutes on the raw traces)."""
    theirs, t_rpni, t_rpni_python = rpni_result
    if python:
        dfa, t_edsm, _, t_edsm_python = learn(samples, edsm, **kwargs)
        slow = f"{seconds(t_edsm_python)} | {t_edsm_python / t_rpni_python:.2f}×"
    else:
        dfa, t_edsm, _ = measure(lambda: edsm(samples, **kwargs))
        slow = "not run | "
    EDSM_ROWS.append(f"| {name} | {seconds(t_rpni)} | {seconds(t_edsm)} | **{t_edsm / t_rpni:.2f}×** | "
                     f"{seconds(t_rpni_python)} | {slow} | "
                     f"{theirs.num_states} / {dfa.num_states} | {accuracy(theirs):.3f} / {accuracy(dfa):.3f} |")


def bench_abbadingo(states, symbols, count, seed):
    target = random_dfa(states, symbols, seed=seed, dead_fraction=0.0, accept_fraction=0.5)
    train = abbadingo(target, count, seed + 1)
    test = abbadingo(target, 2000, seed + 2)
    dfa, t_ours, m_ours, t_python = learn(train, alphabet_size=symbols)
    model, t_them, m_them = measure(lambda: run_aalpy(train, "dfa"))
    acc_ours = sum(bool(dfa.accepts([s])[0]) == label for s, label in test) / len(test)
    acc_them = sum(aalpy_predict(model, s) == label for s, label in test) / len(test)
    name = f"(a) {states} st / Σ={symbols}, {count:,} strings"
    row(name, (dfa.num_states, acc_ours, t_ours, m_ours), t_python,
        (len(model.states), acc_them, t_them, m_them), pta_nodes(train))
    edsm_row(name, train, {"alphabet_size": symbols}, (dfa, t_ours, t_python),
             lambda learned: sum(bool(out) == label for out, (_, label) in
                                 zip(learned.accepts([s for s, _ in test]).tolist(), test)) / len(test))


def bench_traces(count, seed, raw):
    episodes = quest_episodes(count, seed)
    test = quest_episodes(500, seed + 1)
    if not raw:
        episodes, test = drop_zero(episodes), drop_zero(test)
    alphabet_size = len(ALPHABET)
    dfa, t_ours, m_ours, t_python = learn(episodes, alphabet_size=alphabet_size, alphabet=ALPHABET)
    data = aalpy_prefix_data(episodes)
    model, t_them, m_them = measure(lambda: run_aalpy(data, "moore"))
    prefixes = [(seq[:i], labels[i]) for seq, labels in test for i in range(len(labels))]
    outs = dfa.output([s for s, _ in prefixes]).tolist()
    acc_ours = sum(o == label for o, (_, label) in zip(outs, prefixes)) / len(prefixes)
    acc_them = sum(aalpy_predict(model, s) == label for s, label in prefixes) / len(prefixes)
    equal = "≡ target" if dfa.equivalent(quest_dfa()) is None else "≠ target"
    row(f"(b) {count:,} episodes, {'raw' if raw else 'dropped 0'} ({equal})",
        (dfa.num_states, acc_ours, t_ours, m_ours), t_python, (len(model.states), acc_them, t_them, m_them),
        pta_nodes(episodes))
    edsm_row(f"(b) {count:,} episodes, {'raw' if raw else 'dropped 0'}", episodes,
             {"alphabet_size": alphabet_size, "alphabet": ALPHABET}, (dfa, t_ours, t_python),
             lambda learned: sum(o == label for o, (_, label) in zip(
                 learned.output([s for s, _ in prefixes]).tolist(), prefixes)) / len(prefixes), python=not raw)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--quick", action="store_true", help="small sizes (smoke test)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    start = time.perf_counter()
    rpni([([1], True)])  # numba: compile, or load the compiled loop from its cache
    edsm([([1], True)])
    backend = f"numba {numba.__version__}" if numba is not None else "pure Python (numba not installed)"
    print(f"machine: {platform.processor() or platform.machine()}, {platform.python_version()}, "
          f"torch {torch.__version__}, seed {args.seed}; default backend {backend}, first call "
          f"{time.perf_counter() - start:.2f} s\n")
    print("| set | PTA nodes | ours (s) | ours, Python (s) | AALpy (s) | speed-up | speed-up, Python "
          "| ours peak MiB | AALpy peak MiB | states ours / AALpy | held-out acc ours / AALpy |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    sizes = (1000, 5000) if args.quick else (1000, 5000, 20000)
    for states, symbols in ((8, 8), (32, 2)):
        for count in sizes:
            bench_abbadingo(states, symbols, count, args.seed)
    episodes = 500 if args.quick else 5000
    bench_traces(episodes, args.seed, raw=True)
    bench_traces(episodes, args.seed, raw=False)
    print("\n| set | RPNI (s) | EDSM (s) | EDSM / RPNI | RPNI, Python (s) | EDSM, Python (s) | EDSM / RPNI, Python "
          "| states RPNI / EDSM | held-out acc RPNI / EDSM |")
    print("|---|---|---|---|---|---|---|---|---|")
    print("\n".join(EDSM_ROWS))


if __name__ == "__main__":
    main()
