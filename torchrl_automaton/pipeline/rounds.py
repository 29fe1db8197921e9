"""``loop.mode=rounds``: the bidirectional loop, where the student's experience flows back.

The one-shot pipeline (``loop.mode=once``) collects the offline dataset, learns the DFA and the
surrogate, plans the teacher and hands its table to the student, each once: a wrong DFA is
never corrected, and the dataset must be large enough for the learner to be right first time.
In rounds the pipeline starts from a small dataset and the student's own episodes feed back:

1. the student acts and learns for ``loop.round_frames`` env frames from the current transfer
   (its env ends episodes itself: the DFA does not terminate them, so an episode the DFA
   misjudges runs on to the env's own verdict);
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

from torchrl_automaton.automata import DFA, EpisodeEnd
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


class EpisodeRecorder:
    """The student's collected batches ``[rows, T]``, cut into labelled episodes.

    Called with every batch the collector returns (:func:`~torchrl_automaton.trainers.train`'s
    ``on_batch``). An episode ends at the step whose ``("next", "done")`` is set: a success
    where ``("next", "success")`` is, a failure where the env terminated it otherwise, a time-out
    where it was truncated. :meth:`episodes` also returns the episodes still running (the round
    ended in them) as time-outs: every prefix of such an episode is neutral, which is what the
    env said of it.

    Args:
        rows: the env's batch size (the collector's rows).
        meta: the offline dataset's metadata (env signature, alphabet), which the episodes share.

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

    def __init__(self, rows: int, meta: Mapping[str, Any]) -> None:
        if isinstance(rows, bool) or not isinstance(rows, int) or rows < 1:
            raise ValueError(f"rows must be a positive int, got {rows!r}")
        self.rows = rows
        self.meta = dict(meta) | {"behaviour": {"policy": "student"}}
        self._chunks: list[tuple[torch.Tensor, ...]] = []
        self._begun = torch.zeros(rows, dtype=torch.long)  # episodes each row has begun before this batch
        self._ends: dict[int, int] = {}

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
        if bool(done.any()):
            end = torch.where(flag("success"), int(EpisodeEnd.SUCCESS),
                              torch.where(flag("terminated"), int(EpisodeEnd.FAILURE), int(EpisodeEnd.TIMEOUT)))
            self._ends.update(zip(key[done].tolist(), end[done].tolist()))
        self._begun += done.long().sum(1)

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


def extend_counts(model: TransitionModel, episodes: OfflineDataset) -> tuple[TransitionModel, int]:
    """``model``'s counts plus the ``episodes``' transitions through its φ_s and φ_a, and how
    many (s, a) pairs the episodes visit that ``model`` had never counted."""
    added = TransitionModel.from_dataset(episodes, model.state_abstraction(), model.action_abstraction())
    new_pairs = int((added.visited & ~model.visited).sum())
    info = dict(model.info)
    counted = info.get("dataset", {})
    info["dataset"] = {**counted, "episodes": counted.get("episodes", 0) + episodes.num_episodes,
                       "steps": counted.get("steps", 0) + episodes.num_steps}
    extended = TransitionModel(model.label_counts + added.label_counts, model.start_counts + added.start_counts,
                               model.alphabet, alpha=model.alpha, support=model.support, grid_shape=model.grid_shape,
                               info=info)
    return extended, new_pairs


def train_in_rounds(cfg: Config, dfa: DFA, *, teacher: TeacherFile | None, surrogate: Surrogate | None,
                    dataset: OfflineDataset | None, logger=None) -> Student:
    """The student stage of ``loop.mode=rounds`` (see the module docstring): the student of
    :func:`~torchrl_automaton.pipeline.stages.student`, trained in rounds of at most
    ``loop.round_frames`` frames, with the DFA, the surrogate and the teacher re-learned from its
    episodes between rounds. A round also ends at the first collection batch that completes a
    counterexample (an episode that ended, or one still running: the env went on after each of
    its prefixes), so that the student does not repeat a refuted plan for the rest of it.

    The student is evaluated greedily at 0 and every ``algo.eval_every`` frames (and at the
    end), as :func:`~torchrl_automaton.trainers.train` evaluates a one-shot student: a round
    ends at each of those frames, and its evaluation is taken before the hand-over. Its
    ``figures["rounds"]`` record every round (frames, episodes, counterexamples, new pairs,
    whether the DFA was re-learned and the teacher re-planned, the DFA's size) and the final DFA."""
    name = env_name(cfg)
    reference = make_env(name, **stages.env_kwargs(cfg))
    truth = ground_truth_dfa(reference)
    learner = stages.LEARNERS[cfg.automaton.learner]
    setup = stages._student_setup(cfg, dfa, teacher, surrogate, dataset)
    student_cfg, env, agent = setup.cfg, setup.env, setup.agent
    eval_env = setup.env_fn(student_cfg.eval_episodes, student_cfg.seed + 1, False)
    # no dataset (dataset.episodes=0): the episodes take the student env's own signature
    meta = dataset.meta if dataset is not None else env_signature(reference) | {"env": name, "role": "student"}
    traces = [] if dataset is None else dataset.traces(collapse_repeats=cfg.collapse_repeats)
    alphabet = tuple(meta["alphabet"])
    model = surrogate.model if surrogate is not None else None
    own = torch.zeros(agent.table.table.shape, dtype=torch.bool)
    total, grid = student_cfg.total_frames, student_cfg.eval_every or student_cfg.total_frames
    frames = grad_steps = 0
    metrics: list[dict[str, float]] = []
    rounds: list[dict[str, Any]] = []

    def evaluated() -> None:
        row = {"frames": frames, "grad_steps": grad_steps, **evaluate(eval_env, agent.policy)}
        metrics.append(row)
        if logger is not None:
            for key, value in row.items():
                if key != "frames":
                    logger.log_scalar(key, value, step=frames)

    evaluated()
    while frames < total:
        index = len(rounds)
        seed = (student_cfg.seed + 7919 * index) % (MAX_SEED + 1)
        limit = min(cfg.loop.round_frames, total - frames, grid - frames % grid)
        round_cfg = dataclasses.replace(student_cfg, seed=seed, progress=False, total_frames=limit,
                                        init_random_frames=max(student_cfg.init_random_frames - frames, 0))
        recorder = EpisodeRecorder(student_cfg.num_envs, meta)

        def refuted(batch: TensorDictBase) -> bool:
            # A running episode is evidence too: the env went on after each of its prefixes. A
            # trace's outputs change only at an event or an episode's end: other batches add none.
            recorder(batch)
            nxt = batch.get("next")
            if not bool((nxt.get("label") != 0).any() or nxt.get("done").any()):
                return False
            return bool(counterexamples(dfa, recorder.episodes().traces(cfg.collapse_repeats)))

        before = agent.table.table.detach().clone()
        env.set_seed(seed)
        result = train(env, round_cfg, agent=agent, keep_experience=False, on_batch=refuted, evaluations=False)
        own |= agent.table.table.detach() != before
        frames, grad_steps = frames + result.frames, grad_steps + result.grad_steps
        if frames % grid == 0 or frames >= total:  # the collector ends on a whole batch, past total
            evaluated()

        episodes = recorder.episodes()
        new_traces = episodes.traces(collapse_repeats=cfg.collapse_repeats)
        wrong = counterexamples(dfa, new_traces)
        traces.extend(new_traces)
        record = {"round": index, "frames": frames, "episodes": episodes.num_episodes,
                   "successes": int((episodes.ends == EpisodeEnd.SUCCESS).sum()), "counterexamples": len(wrong),
                   "new_pairs": 0, "relearned": False, "replanned": False}
        new_dfa = dfa
        if wrong:
            new_dfa = learner(traces, alphabet_size=len(alphabet), alphabet=alphabet)
            record["relearned"] = new_dfa != dfa
        replan = bool(record["relearned"])
        if model is not None:
            model, record["new_pairs"] = extend_counts(model, episodes)
            replan = replan or (cfg.loop.replan_on_new_pairs and record["new_pairs"] > 0)
        record["replanned"] = replan and cfg.distill
        record["dfa_states"] = new_dfa.num_states
        record["equivalent_to_truth"] = None if truth is None else new_dfa.equivalent(truth) is None
        record["equivalent_on_feasible"] = feasible_difference(reference, new_dfa, truth)["equivalent_on_feasible"]
        if record["relearned"] or record["replanned"]:
            agent, env, eval_env, own = _handed_over(cfg, agent, env, eval_env, own, dfa, new_dfa, traces, teacher,
                                                     model, surrogate, dataset)
        if record["relearned"]:
            print(f"[rounds] {frames:,} frames: {len(wrong)} counterexample(s) in {episodes.num_episodes} episodes; "
                  f"re-learned a {new_dfa.num_states}-state DFA" + (
                      "" if truth is None else f" (equivalent to the true one: {record['equivalent_to_truth']}, "
                      f"on every sequence the env can produce: {record['equivalent_on_feasible']})"))
        if logger is not None:
            for key in ("counterexamples", "new_pairs", "dfa_states"):
                logger.log_scalar(f"rounds/{key}", record[key], step=frames)
        dfa = new_dfa
        rounds.append(record)
    figures = {**setup.figures, "rounds": {
        "rounds": len(rounds), "round_frames": cfg.loop.round_frames, "relearns": sum(r["relearned"] for r in rounds),
        "replans": sum(r["replanned"] for r in rounds), "student_episodes": sum(r["episodes"] for r in rounds),
        "counterexamples": sum(r["counterexamples"] for r in rounds), "dfa_states": dfa.num_states,
        "equivalent_to_truth": None if truth is None else dfa.equivalent(truth) is None,
        "equivalent_on_feasible": feasible_difference(reference, dfa, truth)["equivalent_on_feasible"],
        "dfa": dfa.to_dict(), "history": rounds}}
    return Student(loss=agent.loss.state_dict(), config=dataclasses.asdict(student_cfg), metrics=metrics,
                   figures=figures)


def _handed_over(cfg: Config, agent, env, eval_env, own: torch.Tensor, old_dfa: DFA, new_dfa: DFA,
                 traces: list[Trace], teacher: TeacherFile | None, model: TransitionModel | None,
                 surrogate: Surrogate | None, dataset: OfflineDataset | None):
    """The student after a re-learn or a re-plan: its agent, training env, eval env and ``own`` mask."""
    replanned = None
    if cfg.distill:
        replanned = Surrogate(model, surrogate.time_limit, surrogate.source)
        # the lift reads the table alone; the one-shot teacher's Q_avg belongs to its DFA
        teacher = dataclasses.replace(teacher, table=stages.plan_table(cfg, replanned, new_dfa), dfa=new_dfa,
                                      automaton_q=AutomatonQ.zeros(new_dfa.num_states, new_dfa.alphabet_size,
                                                                   alphabet=new_dfa.alphabet))
    table = agent.table.table.detach()
    if new_dfa == old_dfa:  # the same automaton: only the lift changes
        fresh = lift_teacher_table(torch.empty_like(table), teacher.table, model.state_abstraction())
        kept, own = keep_own_entries(table, own, fresh)
        with torch.no_grad():
            agent.table.table.copy_(kept)
        return agent, env, eval_env, own
    # A new automaton: a new product env and a new table over its states.
    rebuilt = stages._student_setup(cfg, new_dfa, teacher, replanned, dataset)
    kept, own = keep_own_entries(table, own, rebuilt.agent.table.table.detach(),
                                 correspondence(old_dfa, new_dfa, traces))
    with torch.no_grad():
        rebuilt.agent.table.table.copy_(kept)
        rebuilt.agent.exploration.eps.copy_(agent.exploration.eps)  # the schedule goes on where it was
    eval_env = rebuilt.env_fn(rebuilt.cfg.eval_episodes, rebuilt.cfg.seed + 1, False)
    return rebuilt.agent, rebuilt.env, eval_env, own
