"""loop.mode=rounds (pipeline.rounds): the student's episodes flow back into the DFA and the
surrogate; summary.json counts every env frame."""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from tensordict import TensorDict
from train_helpers import compose

from torchrl_automaton.automata import DFA, EpisodeEnd, rpni
from torchrl_automaton.automata.samples import label_prefixes, random_dfa, random_strings
from torchrl_automaton.data import OfflineDataset, collect_dataset
from torchrl_automaton.envs import make_env
from torchrl_automaton.pipeline import rounds as rounds_module
from torchrl_automaton.pipeline import run, stages
from torchrl_automaton.pipeline.config import GRID_DOMAINS, check
from torchrl_automaton.pipeline.rounds import (
    EpisodeRecorder,
    correspondence,
    counterexamples,
    extend_counts,
    keep_own_entries,
)
from torchrl_automaton.surrogate import GridCoarsening, Identity, TransitionModel

# A tabular Dungeon Quest run in rounds, small enough for seconds.
ROUNDS = ("env=dungeon_quest", "algo=qlearning", "loop=rounds", "dataset.episodes=30", "dataset.batch_size=30",
          "env.teacher_frames=512", "env.frames.qlearning=1536", "loop.round_frames=512", "algo.eval_every=500",
          "progress=false", "logger=none")


@pytest.fixture(scope="module")
def meta():
    return collect_dataset("dungeon_quest", num_episodes=1, batch_size=1).meta


def _stream(rows: int, steps: int, seed: int) -> TensorDict:
    """A random [rows, steps] stream of Dungeon Quest-shaped steps with episode ends."""
    gen = torch.Generator().manual_seed(seed)
    done = torch.rand(rows, steps, generator=gen) < 0.2
    success = done & (torch.rand(rows, steps, generator=gen) < 0.3)
    terminated = done & (success | (torch.rand(rows, steps, generator=gen) < 0.5))
    flag = lambda t: t.unsqueeze(-1)  # noqa: E731
    return TensorDict({"position": torch.randint(0, 100, (rows, steps), generator=gen),
                       "action": torch.randint(0, 4, (rows, steps), generator=gen),
                       "next": {"position": torch.randint(0, 100, (rows, steps), generator=gen),
                                "label": torch.randint(0, 5, (rows, steps), generator=gen),
                                "done": flag(done), "success": flag(success), "terminated": flag(terminated)}},
                      [rows, steps])


@settings(max_examples=25, deadline=None)
@given(rows=st.integers(1, 4), steps=st.integers(1, 30), seed=st.integers(0, 10_000),
       cuts=st.lists(st.integers(1, 29), max_size=4))
def test_the_recorder_cuts_the_same_episodes_however_the_stream_is_batched(meta, rows, steps, seed, cuts):
    stream = _stream(rows, steps, seed)
    whole, pieces = EpisodeRecorder(rows, meta), EpisodeRecorder(rows, meta)
    whole(stream)
    bounds = [0, *sorted({c for c in cuts if c < steps}), steps]
    for start, stop in zip(bounds, bounds[1:]):
        pieces(stream[:, start:stop])
    a, b = whole.episodes(), pieces.episodes()
    assert (a.steps == b.steps).all() and (a.episodes == b.episodes).all()
    # every step is in one episode, and each row's episodes are its steps in time order
    assert a.num_steps == rows * steps
    done = stream["next", "done"].squeeze(-1)
    assert a.num_episodes == int(done.sum()) + int((~done[:, -1]).sum())
    ended = int(done.sum())
    expected = torch.where(stream["next", "success"].squeeze(-1)[done], int(EpisodeEnd.SUCCESS),
                           torch.where(stream["next", "terminated"].squeeze(-1)[done], int(EpisodeEnd.FAILURE),
                                       int(EpisodeEnd.TIMEOUT)))
    assert sorted(a.ends.tolist()) == sorted(expected.tolist() + [int(EpisodeEnd.TIMEOUT)] * (a.num_episodes - ended))


@settings(max_examples=40, deadline=None)
@given(rows=st.integers(1, 3), steps=st.integers(1, 25), seed=st.integers(0, 10_000), states=st.integers(1, 4),
       cut=st.integers(1, 24))
def test_the_recorders_running_check_agrees_with_the_traces_counterexamples(meta, rows, steps, seed, states, cut):
    dfa = random_dfa(states, 5, seed)
    stream = _stream(rows, steps, seed)
    recorder = EpisodeRecorder(rows, meta, dfa)
    for part in (stream[:, :cut], stream[:, cut:]):
        if part.batch_size[1]:
            recorder(part)
            assert recorder.refuted == bool(counterexamples(dfa, recorder.episodes().traces()))


def test_the_recorder_reads_one_hot_actions_and_refuses_another_batch_shape(meta):
    stream = _stream(2, 5, 0)
    plain, hot = EpisodeRecorder(2, meta), EpisodeRecorder(2, meta)
    plain(stream)
    hot(stream.clone().set("action", torch.nn.functional.one_hot(stream["action"], 4)))
    assert torch.equal(plain.episodes().steps["action"], hot.episodes().steps["action"])
    with pytest.raises(ValueError, match=r"\[rows=2, T\]"):
        plain(stream[0])


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), states=st.integers(2, 5))
def test_counterexamples_are_the_traces_the_dfa_does_not_reproduce(seed, states):
    target, other = random_dfa(states, 3, seed), random_dfa(states, 3, seed + 1)
    traces = random_strings(target, 20, 6, seed)
    wrong = counterexamples(other, traces)
    assert counterexamples(target, traces) == []
    outputs = [other.output([seq[:k] for k in range(len(seq) + 1)]).tolist() for seq, _ in traces]
    assert wrong == [i for i, ((_, out), said) in enumerate(zip(traces, outputs)) if said != out]


def test_a_counterexample_is_an_episode_the_env_went_on_after():
    goal = DFA.from_transitions(2, ("none", "key", "chest"), {(0, 1): 1}, accepting=[1])
    # the env did not end after "key": the DFA's acceptance there is refuted
    assert counterexamples(goal, [([1, 2], [0, 0, 1]), ([2], [0, 0])]) == [0]


@settings(max_examples=40, deadline=None)
@given(p=st.integers(1, 4), q=st.integers(1, 3), a=st.integers(1, 3), seed=st.integers(0, 10_000))
def test_a_replan_keeps_every_entry_the_student_changed_and_lifts_the_others(p, q, a, seed):
    gen = torch.Generator().manual_seed(seed)
    table, fresh = torch.randn(p, q, a, generator=gen), torch.randn(p, q, a, generator=gen)
    own = torch.rand(p, q, a, generator=gen) < 0.5
    kept, mask = keep_own_entries(table, own, fresh)
    assert torch.equal(kept[own], table[own]) and torch.equal(kept[~own], fresh[~own])
    assert torch.equal(mask, own)


def test_a_relearn_keeps_the_students_entries_of_the_states_that_still_mean_the_same():
    alphabet = ("none", "key", "chest")
    # wrong: accepts after "key"; right: needs "key" then "chest"
    wrong = DFA.from_transitions(2, alphabet, {(0, 1): 1}, accepting=[1])
    traces = [([1, 2], [0, 0, 1]), ([2], [0, 0]), ([], [0])]
    right = rpni(traces, alphabet_size=3, alphabet=alphabet)
    assert counterexamples(right, traces) == [] and right != wrong
    mapping = correspondence(wrong, right, traces)
    after_key = right.run([[1]]).item()
    # the start state means the same in both; old state 1 split into "after key" and "accepted"
    assert mapping == {0: 0, after_key: 1, right.run([[1, 2]]).item(): 1}
    assert right.num_states == 3
    table = torch.arange(2 * 2 * 4, dtype=torch.float32).view(2, 2, 4)
    own = torch.zeros(2, 2, 4, dtype=torch.bool)
    own[:, 0, :2] = True
    own[:, 1, 3] = True
    fresh = torch.full((2, right.num_states, 4), -1.0)
    kept, mask = keep_own_entries(table, own, fresh, mapping)
    assert torch.equal(kept[:, 0, :2], table[:, 0, :2])  # the student's own, carried over
    assert bool((kept[:, 0, 2:] == -1).all())  # not its own: the new lift
    assert torch.equal(kept[:, after_key, 3], table[:, 1, 3]) and bool((kept[:, after_key, :3] == -1).all())
    assert torch.equal(mask[:, after_key], own[:, 1])


def test_the_surrogates_counts_are_extended_by_the_students_steps_each_counted_once(meta):
    data = collect_dataset("dungeon_quest", num_episodes=8, batch_size=8, seed=0)
    model = TransitionModel.from_dataset(data, Identity(100, (10, 10)), Identity(4))
    recorder, stream = EpisodeRecorder(3, meta), _stream(3, 40, 1)
    recorder(stream[:, :17])
    extended, new_pairs = extend_counts(model, *recorder.new_transitions())
    recorder(stream[:, 17:])
    extended, _ = extend_counts(extended, *recorder.new_transitions())
    # the same as counting the recorded episodes whole: no step twice, every episode start once
    whole = TransitionModel.from_dataset(recorder.episodes(), Identity(100, (10, 10)), Identity(4))
    assert torch.equal(extended.label_counts, model.label_counts + whole.label_counts)
    assert torch.equal(extended.start_counts, model.start_counts + whole.start_counts)
    first = TransitionModel.from_transitions(*(t for t in _first_part(stream[:, :17], meta)), 100, 4, data.alphabet)
    assert new_pairs == int((first.visited & ~model.visited).sum()) > 0
    assert extended.state_abstraction() == model.state_abstraction()
    coarse = TransitionModel.from_dataset(data, GridCoarsening((10, 10), 2), Identity(4))
    assert extend_counts(coarse, *EpisodeRecorder(3, meta).new_transitions())[0].num_states == 25


def _first_part(stream, meta):
    recorder = EpisodeRecorder(stream.batch_size[0], meta)
    recorder(stream)
    position, action, next_position, label, starts = recorder.new_transitions()
    return position, action, next_position, label, starts


def test_a_wrong_initial_dfa_is_corrected_by_the_students_own_episodes(monkeypatch):
    handovers = []
    real = rounds_module._handed_over

    def watched(cfg, loop, new_dfa, *rest):
        before, mine, old_dfa = loop.agent.table.table.detach().clone(), loop.own.clone(), loop.dfa
        real(cfg, loop, new_dfa, *rest)
        handovers.append((before, mine, loop.agent.table.table.detach().clone(), old_dfa, new_dfa, list(loop.traces)))

    monkeypatch.setattr(rounds_module, "_handed_over", watched)
    cfg = compose(*ROUNDS)
    check(cfg)
    dataset = stages.collect(cfg)
    truth = make_env("dungeon_quest").task_dfa()
    # accepts as soon as the key is picked up: the true task goes on from there
    wrong = DFA.from_transitions(2, truth.alphabet, {(0, truth.alphabet.index("key")): 1}, accepting=[1])
    surrogate = stages.surrogate(cfg, dataset)
    teacher = stages.teacher(cfg, surrogate, wrong)
    student = stages.student(cfg, wrong, teacher=teacher, surrogate=surrogate, dataset=dataset)
    rounds = student.figures["rounds"]
    first = rounds["history"][0]
    assert first["counterexamples"] > 0 and first["relearned"]
    # evaluated where a one-shot student is (algo.eval_every=500 frames after the last evaluation,
    # on whole batches of 64), whatever the rounds
    assert [row["frames"] for row in student.metrics] == [0, 512, 1024, 1536]
    assert rounds["history"][-1]["frames"] == 1536
    # the first round ended at the batch that showed its first counterexample, not at 512 frames
    assert first["frames"] < 512
    final = DFA.from_dict(rounds["dfa"])
    assert final != wrong and final.num_states == rounds["dfa_states"]
    key = truth.alphabet.index("key")
    assert label_prefixes(final, [key])[-1] != label_prefixes(wrong, [key])[-1]  # "key" alone no longer accepts
    assert counterexamples(final, dataset.traces()) == []  # and the offline traces still hold
    # every hand-over kept the entries the student had changed (in the states that still mean the same)
    assert handovers and any(mine.any() for _, mine, *_ in handovers)
    for before, mine, after, old_dfa, new_dfa, traces in handovers:
        mapping = {q: q for q in range(old_dfa.num_states)} if new_dfa == old_dfa else \
            correspondence(old_dfa, new_dfa, traces)
        for new_state, old_state in mapping.items():
            kept = mine[:, old_state]
            assert torch.equal(after[:, new_state][kept], before[:, old_state][kept])


def test_env_frames_to_90_adds_up_every_frame_spent_and_a_rerun_repeats_the_rounds(tmp_path):
    out = tmp_path / "run"
    summary = run(compose(*ROUNDS, "algo.eps_end=0.1"), out)
    again = run(compose(*ROUNDS, "algo.eps_end=0.1"), tmp_path / "again")
    assert again["rounds"] == summary["rounds"] and again["student"] == summary["student"]
    offline = OfflineDataset.load(out / "dataset").num_steps  # counted again, from the files
    frames = summary["frames"]
    assert frames == {"offline": offline, "teacher_map": 0, "student": 1536, "before_student": offline,
                      "total": offline + 1536}
    assert summary["rounds"]["history"][-1]["frames"] == 1536
    # a budget that is not a whole number of batches: the last evaluation is where the collector ended
    odd = run(compose(*ROUNDS, "env.frames.qlearning=1000", "loop.round_frames=1024", "algo.eval_every=0"),
              tmp_path / "odd")
    assert odd["student"]["frames"] == odd["frames"]["student"] == 1024
    reached = summary["student"]["frames_to_90"]
    expected = None if reached is None else offline + reached
    assert summary["student"]["env_frames_to_90"] == expected


def test_a_one_shot_student_at_90_percent_from_the_start_has_spent_exactly_its_dataset(tmp_path):
    summary = run(compose("env=dungeon_quest", "algo=qlearning", "loop=once", "dataset.episodes=1500",
                          "env.frames.qlearning=512", "env.teacher_frames=512", "progress=false", "logger=none"),
                  tmp_path / "once")
    assert summary["student"]["frames_to_90"] == 0
    assert summary["student"]["env_frames_to_90"] == OfflineDataset.load(tmp_path / "once" / "dataset").num_steps


def test_jirps_loop_starts_from_no_data_and_learns_the_dfa_from_its_own_episodes(tmp_path):
    overrides = [o for o in ROUNDS if not o.startswith(("dataset.", "env="))]  # OfficeWorld: a plant ends it soon
    summary = run(compose(*overrides, "env=officeworld", "dataset.episodes=0", "distill=false", "baseline=crm"),
                  tmp_path / "jirp")
    assert "dataset" not in summary and summary["frames"]["before_student"] == 0
    assert summary["dfa"]["states"] == 1  # the hypothesis before any episode: accepts and rejects nothing
    assert not (tmp_path / "jirp" / "dataset").exists()
    rounds = summary["rounds"]
    assert rounds["relearns"] >= 1 and rounds["dfa_states"] > 1
    assert sum(r["counterexamples"] for r in rounds["history"]) == rounds["counterexamples"] > 0


def test_the_teacher_maps_frames_are_counted_and_a_true_dfa_run_spends_none(tmp_path):
    paper = run(compose("env=dungeon_quest", "algo=qlearning", "transfer=paper", "env.surrogate_source=teacher_env",
                        "dataset.episodes=30", "dataset.batch_size=30", "surrogate.episodes=20",
                        "env.teacher_frames=512", "env.frames.qlearning=512", "progress=false", "logger=none",
                        "teacher_method=planning"), tmp_path / "paper")
    teacher_map = paper["surrogate"]["transitions"]
    assert paper["frames"]["teacher_map"] == teacher_map > 0
    assert paper["frames"]["before_student"] == paper["dataset"]["steps"] + teacher_map
    oracle = run(compose("env=dungeon_quest", "algo=qlearning", "dfa_source=ground_truth", "baseline=crm",
                         "distill=false", "env.frames.qlearning=512", "progress=false", "logger=none"),
                 tmp_path / "oracle")
    assert oracle["frames"]["before_student"] == 0 and "dataset" not in oracle


@pytest.mark.parametrize("override, message", [
    (["algo=dqn"], "a network student has no such entries"),
    (["baseline=no_automaton", "distill=false"], "re-learns the DFA"),
    (["dfa_source=ground_truth"], "re-learns the DFA"),
    (["transfer=advice"], "transfer=lifted, teacher_method=planning"),
    (["teacher_method=qlearning"], "transfer=lifted, teacher_method=planning"),
    (["loop.round_frames=100"], "not a multiple of algo.frames_per_batch"),
    (["collapse_repeats=true"], "symbol by symbol"),
    (["algo.target_update=hard"], "algo.target_update=none"),
    (["loop.mode=sometimes"], "loop.mode must be one of"),
    (["loop.round_frames=0"], "loop.round_frames must be an int >= 1"),
])
def test_a_rounds_config_the_loop_cannot_run_is_refused_before_any_stage(override, message):
    overrides = [o for o in ROUNDS if not o.startswith("algo=")] + (["algo=qlearning"] if override[0] != "algo=dqn"
                                                                     else [])
    with pytest.raises(ValueError, match=message):
        check(compose(*overrides, *override))


def test_loop_rounds_sets_a_small_dataset_that_the_command_line_overrides():
    cfg = compose("env=dungeon_quest", "algo=qlearning", "loop=rounds")
    assert cfg.loop.mode == "rounds" and cfg.dataset.episodes == 25
    assert compose("env=dungeon_quest", "algo=qlearning", "loop=rounds", "dataset.episodes=40").dataset.episodes == 40
    assert compose("env=dungeon_quest").loop.mode == "once" and compose("env=dungeon_quest").dataset.episodes == 2000


@pytest.mark.parametrize("env", GRID_DOMAINS)
def test_the_tabular_method_runs_in_rounds_on_every_grid_and_every_other_method_once(env):
    method = compose(f"env={env}", "algo=qlearning")
    assert (method.loop.mode, method.dataset.episodes, method.dataset.min_successes) == ("rounds", 25, 1)
    check(method)  # a default the loop can run
    for other in (["algo=dqn"], ["distill=false"], ["baseline=crm"], ["dfa_source=ground_truth"],
                  ["transfer=advice"], ["transfer=paper"], ["teacher_method=qlearning"], ["loop=once"]):
        cfg = compose(f"env={env}", *(other if other[0].startswith("algo=") else ["algo=qlearning", *other]))
        assert (cfg.loop.mode, cfg.dataset.episodes, cfg.dataset.min_successes) == ("once", 2000, 0), other


def test_training_stops_after_the_batch_on_which_on_batch_says_so_and_may_skip_evaluation():
    from torchrl_automaton.trainers import QLearningConfig, make_agent_env, train

    cfg = QLearningConfig(target_update="none", replay=False, batch_size=64, lr=0.5, total_frames=640,
                          frames_per_batch=64, num_envs=16, eval_episodes=2)
    base = make_env("dungeon_quest", batch_size=[16], seed=0)
    seen = []

    def third(batch):
        seen.append(batch.numel())
        return len(seen) == 3

    result = train(make_agent_env(base, cfg, base.task_dfa()), cfg, on_batch=third, evaluations=False)
    assert seen == [64, 64, 64] and result.frames == 192 and result.grad_steps == 3
    assert result.metrics == []
    with pytest.raises(ValueError, match="eval_env is required"):
        train(make_agent_env(base, cfg, base.task_dfa()), cfg)


def test_env_termination_tells_the_envs_end_from_the_automatons():
    from torchrl.envs import Compose, TransformedEnv

    from torchrl_automaton.transforms import AutomatonTransform, EnvTermination

    base = make_env("dungeon_quest", batch_size=[1])
    nothing_ends = DFA.from_transitions(1, base.alphabet, {}, accepting=[])
    every_event_ends = DFA.from_transitions(2, base.alphabet, {(0, a): 1 for a in range(1, len(base.alphabet))},
                                            dead=[1])
    plan = base.optimal_actions()  # the shortest solution: its first event is where the second DFA ends it
    for dfa in (nothing_ends, every_event_ends):
        env = TransformedEnv(make_env("dungeon_quest", batch_size=[1]), Compose(EnvTermination(),
                                                                                AutomatonTransform(dfa)))
        assert "env_terminated" in env.observation_spec.keys()
        td = env.reset()
        assert not bool(td["env_terminated"].any())
        for step, action in enumerate(plan):
            td = env.step(td.set("action", torch.tensor([action])))
            nxt = td["next"]
            if bool(nxt["label"].ne(0).any()):
                break
            td = nxt
        assert step < len(plan) - 1  # an event before the task is done
        # the env went on after the event; only the automaton that rejects every event ended the episode
        assert not bool(nxt["env_terminated"].any())
        assert bool(nxt["terminated"].any()) == (dfa is every_event_ends)


def test_the_collection_grows_until_the_data_holds_a_success(tmp_path):
    # OfficeWorld seed 0: its first 100 episodes hold no success, from which RPNI learns no accepting state
    cfg = compose("env=officeworld", "algo=qlearning", "loop=rounds", "dataset.episodes=100", "dataset.batch_size=100")
    first = stages.collect(compose("env=officeworld", "algo=qlearning", "loop=rounds", "dataset.episodes=100",
                                   "dataset.batch_size=100", "dataset.min_successes=0"))
    assert first.num_episodes == 100 and first.summary().successes == 0
    grown = stages.collect(cfg, path=tmp_path / "dataset")
    assert grown.num_episodes % 100 == 0 and grown.num_episodes > 100 and grown.summary().successes >= 1
    assert (grown.steps[:first.num_steps] == first.steps).all()  # the first part is the same collection
    assert OfflineDataset.load(tmp_path / "dataset").num_steps == grown.num_steps
    capped = stages.collect(compose("env=officeworld", "algo=qlearning", "loop=rounds", "dataset.episodes=100",
                                    "dataset.batch_size=100", "dataset.max_episodes=100"))
    assert capped.num_episodes == 100  # no more than dataset.max_episodes, success or not
    with pytest.raises(ValueError, match="dataset.max_episodes=50 is below dataset.episodes=100"):
        check(compose("env=officeworld", "algo=qlearning", "loop=rounds", "dataset.episodes=100",
                      "dataset.max_episodes=50"))
