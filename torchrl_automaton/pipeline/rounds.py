"""``loop.mode=rounds``: the bidirectional loop, where the student's experience flows back.

The one-shot pipeline (``loop.mode=once``) collects the offline dataset, learns the DFA and the
surrogate, plans the teacher and hands its table to the student, each once: a wrong DFA is
never corrected, and the dataset must be large enough for the learner to be right first time.
In rounds the pipeline starts from a small dataset and the student's own episodes feed back:

1. the student acts and learns for ``loop.round_frames`` env frames from the current transfer,
   in env ⊗ DFA as a one-shot student does (the DFA's accepting and dead states end its
   episodes); :class:`~torchrl_automaton.transforms.EnvTermination` keeps the env's own
   termination apart, so that an episode the DFA cut short is labelled by what the env said
   of it: it went on;
2. its episodes (labels, how each ended, every transition) join the evidence;
3. an episode whose labelled prefixes the current DFA mispredicts (a *counterexample*: a
   success the DFA does not accept, a prefix it accepts or rejects after which the env went
   on, ...) re-runs the learner on every trace so far; the episodes' transitions extend the
   surrogate's counts (not rebuilt), and (s, a) pairs it never counted re-plan the teacher
   (``loop.replan_on_new_pairs``), as a new DFA does;
4. the student receives the new plan without losing what it learned: every table entry the
   student changed keeps its value, the others take the new lift; after a new DFA, entries
   are carried over into each automaton state that met a single old state on every prefix
   seen so far (:func:`correspondence`), the others start from the new lift.

With ``distill=false`` there is no teacher: the student is Q-learning on the current
hypothesis automaton, re-learned from counterexamples of its own episodes (JIRP's loop, Xu et
al. 2020, with the initial traces of the offline dataset).
"""

from __future__ import annotations

import dataclasses
from collections import defaultdict
from collections.abc import Mapping, Sequence
from typing import Any

import torch
from tensordict import TensorDict, TensorDictBase

from torchrl_automaton.automata import DFA, EpisodeEnd, Output
from torchrl_automaton.automata.samples import label_prefixes
from torchrl_automaton.data import OfflineDataset, env_signature
from torchrl_automaton.envs import make_env
from torchrl_automaton.envs.feasible import feasible_difference
from torchrl_automaton.labelled_env import ground_truth_dfa
from torchrl_automaton.objectives import AutomatonQ, lift_teacher_table
from torchrl_automaton.pipeline import stages
from torchrl_automaton.pipeline.artifacts import Student, Surrogate
from torchrl_automaton.pipeline.config import Config, env_name
from torchrl_automaton.surrogate import TransitionModel
from torchrl_automaton.trainers import TeacherFile, evaluate, train
from torchrl_automaton.trainers.config import MAX_SEED

__all__ = ["EpisodeRecorder", "correspondence", "counterexamples", "extend_counts", "keep_own_entries",
           "train_in_rounds"]

Trace = tuple[list[int], list[int]]
#: the output an episode's end gives its whole label sequence, by EpisodeEnd
END_OUTPUTS = torch.tensor([int(Output.NEUTRAL), int(Output.ACCEPT), int(Output.DEAD)])


class EpisodeRecorder:
    """The student's collected batches ``[rows, T]``, cut into labelled episodes.

    Called with every batch the collector returns (:func:`~torchrl_automaton.trainers.train`'s
    ``on_batch``). An episode ends at the step whose ``("next", "done")`` is set: a success
    where ``("next", "success")`` is, a failure where the env terminated it otherwise
    (``("next", "env_terminated")``, :class:`~torchrl_automaton.transforms.EnvTermination`'s,
    where present, else ``("next", "terminated")``), a time-out where it was truncated or an
    automaton ended it while the env went on. :meth:`episodes` also returns the episodes still
    running (the round ended in them) as time-outs: every prefix of such an episode is neutral,
    which is what the env said of it.

    Args:
        rows: the env's batch size (the collector's rows).
        meta: the offline dataset's metadata (env signature, alphabet), which the episodes share.
        dfa: the DFA to check the episodes against as they come (``refuted`` turns ``True`` at the
            first step that shows one of them a counterexample), or ``None``.

    Example:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl_automaton.data import collect_dataset
        >>> meta = collect_dataset("dungeon_quest", num_episodes=1, batch_size=1).meta
        >>> flag = lambda *rows: torch.tensor(rows).unsqueeze(-1)
        >>> batch = TensorDict({"position": torch.tensor([[0, 1, 2]]), "action": torch.tensor([[3, 3, 0]]),
        ...                     "next": {"position": torch.tensor([[1, 2, 2]]), "label": torch.tensor([[0, 1, 0]]),
        ...                              "done": flag([False, True, False]), "success": flag([False, True, False]),
        ...                              "terminated": flag([False, True, False])}}, [1, 3])
        >>> recorder = EpisodeRecorder(1, meta)
        >>> recorder(batch)
        >>> episodes = recorder.episodes()
        >>> episodes.lengths.tolist(), episodes.ends.tolist(), episodes.traces()
        ([2, 1], [1, 0], [([1], [0, 1]), ([], [0])])
    """

    def __init__(self, rows: int, meta: Mapping[str, Any], dfa: DFA | None = None) -> None:
        if isinstance(rows, bool) or not isinstance(rows, int) or rows < 1:
            raise ValueError(f"rows must be a positive int, got {rows!r}")
        self.rows = rows
        self.dfa = dfa
        self.refuted = False
        self._omega = torch.zeros(rows, dtype=torch.long)  # each row's DFA state in its current episode
        self.meta = dict(meta) | {"behaviour": {"policy": "student"}}
        self._chunks: list[tuple[torch.Tensor, ...]] = []
        self._starts: list[torch.Tensor] = []  # per chunk: the steps that begin an episode
        self._begun = torch.zeros(rows, dtype=torch.long)  # episodes each row has begun before this batch
        self._fresh = torch.ones(rows, dtype=torch.bool)  # the row's next step begins an episode
        self._ends: dict[int, int] = {}
        self._taken = 0  # chunks new_transitions() has returned

    def __call__(self, batch: TensorDictBase) -> None:
        if batch.batch_dims != 2 or batch.batch_size[0] != self.rows:
            raise ValueError(f"a collected batch must be [rows={self.rows}, T], got {list(batch.batch_size)}")
        rows, steps = batch.batch_size
        nxt = batch.get("next")
        flag = lambda key: nxt.get(key).reshape(rows, steps, -1).any(-1).cpu()  # noqa: E731
        done = flag("done")
        # Episode k of row i is key k·rows + i; its steps arrive in time order.
        episode = self._begun.unsqueeze(1) + done.long().cumsum(1) - done.long()
        key = episode * rows + torch.arange(rows).unsqueeze(1)
        action = batch.get("action").cpu()
        if action.ndim == 3:  # one-hot actions
            action = action.argmax(-1)
        label = nxt.get("label").cpu().reshape(rows, steps)
        self._chunks.append((key, batch.get("position").cpu(), action.long(), label, nxt.get("position").cpu()))
        self._starts.append(torch.cat([self._fresh.unsqueeze(1), done[:, :-1]], 1))
        self._fresh = done[:, -1].clone()
        end = None
        if bool(done.any()):
            if "success" not in nxt.keys():
                raise ValueError("the student env's step output has no 'success' entry: the rounds tell a success "
                                 "from a failure by it")
            ended = flag("env_terminated" if "env_terminated" in nxt.keys() else "terminated")
            end = torch.where(flag("success"), int(EpisodeEnd.SUCCESS),
                              torch.where(ended, int(EpisodeEnd.FAILURE), int(EpisodeEnd.TIMEOUT)))
            self._ends.update(zip(key[done].tolist(), end[done].tolist()))
        self._begun += done.long().sum(1)
        if self.dfa is not None:
            self._check(label, done, end)

    def _check(self, label: torch.Tensor, done: torch.Tensor, end: torch.Tensor | None) -> None:
        """Follow each row's episode through the DFA, as :func:`counterexamples` would judge its
        trace: a state reached by an event must be neutral when another event follows, and the
        state an episode ends in must give its end's output (a running episode: neutral)."""
        delta, outputs = self.dfa.delta, self.dfa.outputs
        neutral = int(Output.NEUTRAL)
        for t in range(label.shape[1]):
            event = label[:, t] != 0
            self.refuted |= bool((event & (outputs[self._omega] != neutral)).any())
            self._omega = torch.where(event, delta[self._omega, label[:, t]], self._omega)
            if end is not None and bool(done[:, t].any()):
                final = END_OUTPUTS[end[:, t]]
                self.refuted |= bool((done[:, t] & (outputs[self._omega] != final)).any())
                self._omega = torch.where(done[:, t], 0, self._omega)
        self.refuted |= bool((outputs[self._omega] != neutral).any())  # running: the env went on

    def new_transitions(self) -> tuple[torch.Tensor, ...]:
        """``(position, action, next_position, label, starts)`` of the steps recorded since the
        last call (``starts``: the positions where an episode began), for :func:`extend_counts`."""
        chunks, starts = self._chunks[self._taken:], self._starts[self._taken:]
        self._taken = len(self._chunks)
        if not chunks:
            return tuple(torch.zeros(0, dtype=torch.long) for _ in range(5))
        position, action, label, next_position = (torch.cat([c[i].flatten(0, 1) for c in chunks])
                                                  for i in (1, 2, 3, 4))
        return position, action, next_position, label, position[torch.cat([m.flatten() for m in starts])]

    def episodes(self) -> OfflineDataset | None:
        """Every episode recorded so far, in (episode index, row) order; ``None`` before any batch."""
        if not self._chunks:
            return None
        key, position, action, label, next_position = (torch.cat([c[i].flatten(0, 1) for c in self._chunks])
                                                        for i in range(5))
        order = torch.sort(key, stable=True).indices
        keys, lengths = torch.unique_consecutive(key[order], return_counts=True)
        ends = torch.tensor([self._ends.get(k, int(EpisodeEnd.TIMEOUT)) for k in keys.tolist()], dtype=torch.long)
        steps = TensorDict({"position": position[order], "action": action[order], "label": label[order],
                            "next": {"position": next_position[order]}}, batch_size=[len(order)])
        episodes = TensorDict({"start": torch.cumsum(lengths, 0) - lengths, "length": lengths, "end": ends,
                               "explorer": torch.zeros(len(keys), dtype=torch.bool)}, batch_size=[len(keys)])
        return OfflineDataset(steps, episodes, self.meta)


def counterexamples(dfa: DFA, traces: Sequence[Trace]) -> list[int]:
    """The indices of the ``traces`` whose labelled prefixes ``dfa`` does not reproduce.

    Example:
        >>> from torchrl_automaton.automata import DFA
        >>> goal = DFA.from_transitions(2, ("none", "goal"), {(0, 1): 1}, accepting=[1])
        >>> counterexamples(goal, [([1], [0, 1]), ([1], [0, 0]), ([], [0])])  # the env went on after "goal"
        [1]
    """
    return [i for i, (seq, outputs) in enumerate(traces) if label_prefixes(dfa, seq) != list(outputs)]


def correspondence(old: DFA, new: DFA, traces: Sequence[Trace]) -> dict[int, int]:
    """``{new state: old state}`` for the states of ``new`` that meet exactly one state of ``old``
    on the prefixes of ``traces``: where everything seen in a state of the re-learned DFA was
    seen in one state of the old, so that a student's values there may be carried over. A state
    the new DFA splits maps to its old one; states it merges (or never met) to none.

    Example:
        >>> from torchrl_automaton.automata import DFA
        >>> old = DFA.from_transitions(2, ("none", "a", "b"), {(0, 1): 1}, accepting=[1])
        >>> new = DFA.from_transitions(3, ("none", "a", "b"), {(0, 1): 1, (1, 2): 2}, accepting=[2])
        >>> correspondence(old, new, [([1, 2], [0, 0, 1])])  # old state 1 split into new 1 and new 2
        {0: 0, 1: 1, 2: 1}
        >>> correspondence(new, old, [([1, 2], [0, 0, 1])])  # new 1 and new 2 merged into old 1
        {0: 0}
    """
    if old.alphabet_size != new.alphabet_size:
        raise ValueError(f"the DFAs read {old.alphabet_size} and {new.alphabet_size} symbols: they must share one "
                         "alphabet")
    old_delta, new_delta = old.delta.tolist(), new.delta.tolist()
    met = {(0, 0)}
    for seq, _ in traces:
        p = q = 0
        for symbol in seq:
            p, q = old_delta[p][symbol], new_delta[q][symbol]
            met.add((p, q))
    olds = defaultdict(set)
    for p, q in met:
        olds[q].add(p)
    return {q: next(iter(ps)) for q, ps in sorted(olds.items()) if len(ps) == 1}


def keep_own_entries(table: torch.Tensor, own: torch.Tensor, fresh: torch.Tensor,
                     mapping: Mapping[int, int] | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """The student's ``table`` ``[P, Ω, A]`` after a re-plan: ``fresh`` (the new lift, ``[P, Ω', A]``)
    wherever the student did not change the entry itself (``own``), its own value where it did.

    ``mapping`` (``{new ω': old ω}``, :func:`correspondence`): after a new DFA, the entries of
    ``ω'`` are the student's of ``ω``; states it does not name start from ``fresh`` and belong to
    nobody. ``None``: the same DFA. Returns the new table and the new ``own`` mask.

    Example:
        >>> import torch
        >>> table, own = torch.tensor([[[1.0, 2.0]]]), torch.tensor([[[True, False]]])
        >>> keep_own_entries(table, own, torch.tensor([[[5.0, 6.0]]]))[0].tolist()
        [[[1.0, 6.0]]]
    """
    if own.shape != table.shape or own.dtype != torch.bool:
        raise ValueError(f"own must be a bool mask of the table's shape {tuple(table.shape)}, got "
                         f"{own.dtype} {tuple(own.shape)}")
    if mapping is None:
        if fresh.shape != table.shape:
            raise ValueError(f"the same DFA keeps the table's shape {tuple(table.shape)}; fresh is "
                             f"{tuple(fresh.shape)}")
        return torch.where(own, table, fresh), own.clone()
    out, kept = fresh.clone(), torch.zeros(fresh.shape, dtype=torch.bool)
    for new_state, old_state in mapping.items():
        out[:, new_state] = torch.where(own[:, old_state], table[:, old_state], fresh[:, new_state])
        kept[:, new_state] = own[:, old_state]
    return out, kept


def extend_counts(model: TransitionModel, position: torch.Tensor, action: torch.Tensor, next_position: torch.Tensor,
                  label: torch.Tensor, starts: torch.Tensor) -> tuple[TransitionModel, int]:
    """``model``'s counts plus these transitions (and episode ``starts``) through its φ_s and φ_a,
    and how many (s, a) pairs they visit that ``model`` had never counted.

    Example:
        >>> import torch
        >>> from torchrl_automaton.surrogate import Identity, TransitionModel
        >>> one = lambda *v: torch.tensor(v, dtype=torch.long)
        >>> model = TransitionModel.from_transitions(one(0), one(0), one(1), one(0), one(0), 2, 2, ("none", "a"),
        ...                                          info={"state_abstraction": Identity(2).to_dict(),
        ...                                                "action_abstraction": Identity(2).to_dict()})
        >>> extended, new_pairs = extend_counts(model, one(1), one(1), one(0), one(1), one())
        >>> extended.num_transitions, new_pairs, extended.start_counts.tolist()
        (2, 1, [1, 0])
    """
    phi_s, phi_a = model.state_abstraction(), model.action_abstraction()
    if phi_s is None or phi_a is None:
        raise ValueError("the surrogate's model records no φ_s/φ_a (TransitionModel.from_dataset records them): the "
                         "student's transitions cannot be counted into it")
    S, A, sigma = model.num_states, model.num_actions, len(model.alphabet)
    s, a, s2 = phi_s(position), phi_a(action), phi_s(next_position)
    index = ((s * A + a) * S + s2) * sigma + label.long()
    added = torch.bincount(index, minlength=S * A * S * sigma).view(S, A, S, sigma)
    new_pairs = int(((added.sum((2, 3)) > 0) & ~model.visited).sum())
    info = dict(model.info)
    counted = info.get("dataset", {})
    info["dataset"] = {**counted, "steps": counted.get("steps", 0) + int(position.numel())}
    extended = TransitionModel(model.label_counts + added, model.start_counts + torch.bincount(phi_s(starts),
                                                                                               minlength=S),
                               model.alphabet, alpha=model.alpha, support=model.support, grid_shape=model.grid_shape,
                               info=info)
    return extended, new_pairs


def train_in_rounds(cfg: Config, dfa: DFA, *, teacher: TeacherFile | None, surrogate: Surrogate | None,
                    dataset: OfflineDataset | None, logger=None) -> Student:
    """The student stage of ``loop.mode=rounds`` (see the module docstring): the student of
    :func:`~torchrl_automaton.pipeline.stages.student`, whose episodes are weighed every
    ``loop.round_frames`` frames, and at once when one of them is a counterexample (an episode
    that ended, or one still running: the env went on after each of its prefixes).

    One :func:`~torchrl_automaton.trainers.train` call runs while the DFA holds, so that the
    episodes run on across rounds as in a one-shot run; a re-plan under the same DFA is handed
    over in place. A new DFA ends the call after that batch's updates: the student is rebuilt
    over the new automaton (its env's episodes restart, their ω belonging to the old one).

    The student is evaluated greedily at 0, whenever ``algo.eval_every`` frames have passed
    since the last evaluation, and at the end, as ``train`` evaluates a one-shot student (no
    hand-over follows the last evaluation: the student saved is the one evaluated). Its
    ``figures["rounds"]`` record every round (frames, episodes, counterexamples, new pairs,
    whether the DFA was re-learned and the teacher re-planned, the DFA's size) and the final DFA."""
    name = env_name(cfg)
    reference = make_env(name, **stages.env_kwargs(cfg))
    truth = ground_truth_dfa(reference)
    learner = stages.LEARNERS[cfg.automaton.learner]
    setup = stages._student_setup(cfg, dfa, teacher, surrogate, dataset)
    student_cfg = setup.cfg
    # no dataset (dataset.episodes=0): the episodes take the student env's own signature
    meta = dataset.meta if dataset is not None else env_signature(reference) | {"env": name, "role": "student"}
    alphabet = tuple(meta["alphabet"])
    every = student_cfg.eval_every or student_cfg.total_frames
    blind = teacher is not None and teacher.success is not None and teacher.success["optimal"] == 0
    if blind and hasattr(setup.agent.exploration, "eps_init"):
        # A surrogate in which no accepting state is reachable (no success in the data, or a DFA
        # without one) lifts only step costs: the start knows no way, so the student explores
        # as one without a teacher until its episodes re-learn the DFA.
        with torch.no_grad():
            for name in ("eps_init", "eps"):
                getattr(setup.agent.exploration, name).fill_(cfg.algo.eps_init)
    loop = _Loop(agent=setup.agent, env=setup.env, eval_env=setup.env_fn(student_cfg.eval_episodes,
                                                                            student_cfg.seed + 1, False),
                 random_start_env=stages.random_start_eval_env(cfg, setup),
                 dfa=dfa, model=surrogate.model if surrogate is not None else None,
                 traces=[] if dataset is None else dataset.traces(collapse_repeats=cfg.collapse_repeats),
                 own=torch.zeros(setup.agent.table.table.shape, dtype=torch.bool))

    def evaluated() -> None:
        loop.last_eval = loop.frames
        row = {"frames": loop.frames, "grad_steps": loop.grad_steps, **evaluate(loop.eval_env, loop.agent.policy)}
        if loop.random_start_env is not None:
            row["random_start_success_rate"] = evaluate(loop.random_start_env, loop.agent.policy)["success_rate"]
        loop.metrics.append(row)
        if logger is not None:
            for key, value in row.items():
                if key != "frames":
                    logger.log_scalar(key, value, step=loop.frames)

    def close_round(recorder: EpisodeRecorder, refuted: bool, final: bool = False) -> DFA:
        """Weigh the round's evidence; re-plan in place under the same DFA; return the DFA to go on
        with. ``final``: the budget's last round, recorded only (the student saved is the one
        evaluated, with this DFA)."""
        running = recorder.episodes().traces(cfg.collapse_repeats)
        wrong = counterexamples(loop.dfa, running) if refuted or final else []
        ended = len(recorder._ends)
        record = {"round": len(loop.rounds), "frames": loop.frames, "episodes": ended - loop.ended_before,
                  "successes": sum(e == EpisodeEnd.SUCCESS for e in recorder._ends.values()) - loop.successes_before,
                  "counterexamples": len(wrong), "new_pairs": 0, "relearned": False, "replanned": False}
        loop.ended_before, loop.successes_before = ended, loop.successes_before + record["successes"]
        new_dfa = loop.dfa
        if wrong and not final:
            new_dfa = learner(loop.traces + running, alphabet_size=len(alphabet), alphabet=alphabet)
            record["relearned"] = new_dfa != loop.dfa
        if loop.model is not None:
            loop.model, record["new_pairs"] = extend_counts(loop.model, *recorder.new_transitions())
        record["replanned"] = cfg.distill and not final and (record["relearned"] or (
            cfg.loop.replan_on_new_pairs and record["new_pairs"] > 0))
        record["dfa_states"] = new_dfa.num_states
        record["equivalent_to_truth"] = None if truth is None else new_dfa.equivalent(truth) is None
        record["equivalent_on_feasible"] = feasible_difference(reference, new_dfa, truth)["equivalent_on_feasible"]
        if record["relearned"]:
            print(f"[rounds] {loop.frames:,} frames: {len(wrong)} counterexample(s); re-learned a "
                  f"{new_dfa.num_states}-state DFA" + (
                      "" if truth is None else f" (equivalent to the true one: {record['equivalent_to_truth']}, "
                      f"on every sequence the env can produce: {record['equivalent_on_feasible']})"))
        elif record["replanned"]:
            loop.own |= loop.agent.table.table.detach() != loop.before
            _handed_over(cfg, loop, loop.dfa, teacher, surrogate, dataset)
            loop.before = loop.agent.table.table.detach().clone()
        if logger is not None:
            for key in ("counterexamples", "new_pairs", "dfa_states"):
                logger.log_scalar(f"rounds/{key}", record[key], step=loop.frames)
        loop.rounds.append(record)
        return new_dfa

    evaluated()
    while loop.frames < student_cfg.total_frames:
        calls = sum(r["relearned"] for r in loop.rounds)
        seed = (student_cfg.seed + 7919 * calls) % (MAX_SEED + 1)
        recorder = EpisodeRecorder(student_cfg.num_envs, meta, loop.dfa)
        loop.ended_before = loop.successes_before = 0
        round_start, new_dfa = loop.frames, loop.dfa
        loop.before = loop.agent.table.table.detach().clone()

        def on_batch(batch: TensorDictBase) -> bool:
            # Called before this batch's updates: the student is as the frames so far left it.
            nonlocal round_start, new_dfa
            if loop.frames - loop.last_eval >= every:
                evaluated()
            recorder(batch)
            loop.frames += batch.numel()
            refuted = recorder.refuted
            if loop.frames >= student_cfg.total_frames:
                return False  # the last batch: its round is recorded after it, with no hand-over
            if refuted or loop.frames - round_start >= cfg.loop.round_frames:
                round_start, new_dfa = loop.frames, close_round(recorder, refuted)
            return new_dfa != loop.dfa

        round_cfg = dataclasses.replace(student_cfg, seed=seed, progress=False,
                                        total_frames=student_cfg.total_frames - loop.frames,
                                        init_random_frames=max(student_cfg.init_random_frames - loop.frames, 0))
        loop.env.set_seed(seed)
        result = train(loop.env, round_cfg, agent=loop.agent, keep_experience=False, on_batch=on_batch,
                       evaluations=False)
        loop.grad_steps += result.grad_steps
        if loop.frames - loop.last_eval >= every or loop.frames >= student_cfg.total_frames:
            evaluated()
        loop.traces += recorder.episodes().traces(cfg.collapse_repeats) if recorder.episodes() is not None else []
        if new_dfa != loop.dfa:
            loop.own |= loop.agent.table.table.detach() != loop.before
            _handed_over(cfg, loop, new_dfa, teacher, surrogate, dataset)
            loop.dfa = new_dfa
        elif loop.frames < student_cfg.total_frames:
            raise RuntimeError("the student's training ended before its budget without a new DFA")  # pragma: no cover
        elif round_start < loop.frames:  # the budget's last, partial round
            close_round(recorder, refuted=False, final=True)
    dfa = loop.dfa
    rounds = loop.rounds
    figures = {**setup.figures, "rounds": {
        "rounds": len(rounds), "round_frames": cfg.loop.round_frames, "relearns": sum(r["relearned"] for r in rounds),
        "replans": sum(r["replanned"] for r in rounds), "student_episodes": sum(r["episodes"] for r in rounds),
        "counterexamples": sum(r["counterexamples"] for r in rounds), "dfa_states": dfa.num_states,
        "explored_without_a_way": blind,
        "equivalent_to_truth": None if truth is None else dfa.equivalent(truth) is None,
        "equivalent_on_feasible": feasible_difference(reference, dfa, truth)["equivalent_on_feasible"],
        "dfa": dfa.to_dict(), "history": rounds}}
    return Student(loss=loop.agent.loss.state_dict(), config=dataclasses.asdict(student_cfg), metrics=loop.metrics,
                   figures=figures)


@dataclasses.dataclass
class _Loop:
    """The state the rounds carry: the student (agent, envs), what it believes (DFA, counts,
    traces) and which of its table's entries are its own."""

    agent: Any
    env: Any
    eval_env: Any
    random_start_env: Any  # None: env.eval_random_starts=0
    dfa: DFA
    model: TransitionModel | None
    traces: list[Trace]
    own: torch.Tensor
    before: torch.Tensor | None = None  # the table at the last hand-over: what the student changed since
    frames: int = 0
    grad_steps: int = 0
    last_eval: int = 0
    ended_before: int = 0
    successes_before: int = 0
    metrics: list[dict[str, float]] = dataclasses.field(default_factory=list)
    rounds: list[dict[str, Any]] = dataclasses.field(default_factory=list)


def _handed_over(cfg: Config, loop: _Loop, new_dfa: DFA, teacher: TeacherFile | None, surrogate: Surrogate | None,
                 dataset: OfflineDataset | None) -> None:
    """Hand the re-planned teacher (or, without one, a fresh table over a new DFA) to the student
    in ``loop``, keeping its own entries (``loop.own``); a new DFA rebuilds its agent and envs."""
    replanned = None
    if cfg.distill:
        replanned = Surrogate(loop.model, surrogate.time_limit, surrogate.source)
        # the lift reads the table alone; the one-shot teacher's Q_avg belongs to its DFA
        teacher = dataclasses.replace(teacher, table=stages.plan_table(cfg, replanned, new_dfa), dfa=new_dfa,
                                      automaton_q=AutomatonQ.zeros(new_dfa.num_states, new_dfa.alphabet_size,
                                                                   alphabet=new_dfa.alphabet))
    table = loop.agent.table.table.detach()
    if new_dfa == loop.dfa:  # the same automaton: only the lift changes
        fresh = lift_teacher_table(torch.empty_like(table), teacher.table, loop.model.state_abstraction())
        kept, loop.own = keep_own_entries(table, loop.own, fresh)
        with torch.no_grad():
            loop.agent.table.table.copy_(kept)
        return
    # A new automaton: a new product env and a new table over its states.
    rebuilt = stages._student_setup(cfg, new_dfa, teacher, replanned, dataset)
    kept, loop.own = keep_own_entries(table, loop.own, rebuilt.agent.table.table.detach(),
                                      correspondence(loop.dfa, new_dfa, loop.traces))
    with torch.no_grad():
        rebuilt.agent.table.table.copy_(kept)
        rebuilt.agent.exploration.eps.copy_(loop.agent.exploration.eps)  # the schedule goes on where it was
    loop.agent, loop.env = rebuilt.agent, rebuilt.env
    loop.eval_env = rebuilt.env_fn(rebuilt.cfg.eval_episodes, rebuilt.cfg.seed + 1, False)
    loop.random_start_env = stages.random_start_eval_env(cfg, rebuilt)
