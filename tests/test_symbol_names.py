"""Symbols are matched by name wherever a DFA, a teacher or a labeller meets an env: an alphabet
of the right size with other or permuted names is never read by position."""

from __future__ import annotations

import json

import pytest
import torch
from torchrl.envs import Compose, TransformedEnv
from train_helpers import run_pipeline

from torchrl_automaton.automata import DFA
from torchrl_automaton.envs import make_env
from torchrl_automaton.transforms import AutomatonTransform, LabelingTransform


def swapped_names(dfa: DFA, a: str, b: str) -> DFA:
    """The same tensors with two symbol names exchanged: another task (b before a)."""
    names = [b if n == a else a if n == b else n for n in dfa.alphabet]
    return DFA(dfa.delta, dfa.accepting, dfa.dead, names)


def test_relabel_permutes_columns_by_name_and_refuses_other_names():
    truth = make_env("dungeon_quest").task_dfa()
    order = ("none", "dragon", "shield", "chest", "key")
    relabelled = truth.relabel(order)
    for name in truth.alphabet:
        assert torch.equal(relabelled.delta[:, order.index(name)], truth.delta[:, truth.alphabet.index(name)])
    assert relabelled.equivalent(truth) is None and truth.relabel(truth.alphabet) is truth
    with pytest.raises(ValueError, match="matched by name"):
        truth.relabel(("none", "wood", "iron", "factory", "home"))


def test_equivalent_compares_by_name():
    truth = make_env("dungeon_quest").task_dfa()
    swapped = swapped_names(truth, "key", "chest")
    word = swapped.equivalent(truth)  # in swapped's symbol indices
    same_names = [truth.alphabet.index(swapped.alphabet[i]) for i in word]
    assert bool(truth.output([same_names]) != swapped.output([word]))  # the counterexample separates them
    with pytest.raises(ValueError, match="matched by name"):  # the right size, other names
        truth.equivalent(DFA(truth.delta, truth.accepting, truth.dead, ("none", "a", "b", "c", "d")))


def test_automaton_transform_refuses_a_dfa_over_other_names():
    env = make_env("dungeon_quest", batch_size=[2])
    truth = env.task_dfa()
    with pytest.raises(ValueError, match="another order: use dfa.relabel"):
        TransformedEnv(env, AutomatonTransform(swapped_names(truth, "key", "chest"))).observation_spec
    with pytest.raises(ValueError, match="matched by name"):
        TransformedEnv(make_env("blind_craftsman", batch_size=[2]),
                       AutomatonTransform(make_env("building_bridge").task_dfa())).observation_spec
    TransformedEnv(env, AutomatonTransform(truth)).rollout(3)  # the matching pair works


def test_a_labeller_and_a_dfa_must_agree_on_names():
    from torchrl.envs import GymEnv

    symbol = torch.zeros(16, dtype=torch.long)
    symbol[15] = 1
    dfa = DFA.from_transitions(2, ("none", "goal"), {(0, 1): 1}, accepting=[1])
    with pytest.raises(ValueError, match=r"names the symbols \('none', 'flag'\)"):
        TransformedEnv(GymEnv("FrozenLake-v1"), Compose(
            LabelingTransform(lambda obs: symbol[obs.argmax(-1)], ("none", "flag")),
            AutomatonTransform(dfa))).observation_spec
    TransformedEnv(GymEnv("FrozenLake-v1"), Compose(
        LabelingTransform(lambda obs: symbol[obs.argmax(-1)], ("none", "goal")), AutomatonTransform(dfa))).rollout(2)


def test_a_labeller_given_a_symbol_count_feeds_a_named_dfa_by_position():
    from torchrl.envs import GymEnv

    symbol = torch.zeros(16, dtype=torch.long)
    symbol[15] = 1
    dfa = DFA.from_transitions(2, ("none", "goal"), {(0, 1): 1}, accepting=[1])
    unnamed = LabelingTransform(lambda obs: symbol[obs.argmax(-1)], 2)
    assert unnamed.alphabet is None and unnamed.num_symbols == 2
    down, right = torch.tensor([0, 1, 0, 0]), torch.tensor([0, 0, 1, 0])
    env = TransformedEnv(GymEnv("FrozenLake-v1", is_slippery=False), Compose(unnamed, AutomatonTransform(dfa)))
    rollout = env.rollout(6, actions=torch.stack([down, down, right, down, right, right]))
    assert rollout["next", "label"].tolist() == [0, 0, 0, 0, 0, 1]  # symbol 1 is the DFA's "goal"
    assert rollout["next", "automaton_state"][-1].item() == 1
    with pytest.raises(ValueError, match="takes 3 values but the DFA alphabet has only 2"):
        TransformedEnv(GymEnv("FrozenLake-v1"), Compose(
            LabelingTransform(lambda obs: symbol[obs.argmax(-1)], 3), AutomatonTransform(dfa))).observation_spec


def test_a_dfa_file_with_permuted_names_is_read_by_name(tmp_path):
    truth = make_env("dungeon_quest").task_dfa()
    path = tmp_path / "dfa.json"
    swapped_names(truth, "key", "chest").save(path)  # before: reported equivalent to the ground truth
    summary = run_pipeline(tmp_path / "run", f"dfa_path={path}", "stop_after=rpni")
    assert summary["dfa"]["equivalent_to_truth"] is False
    saved = DFA.load(tmp_path / "run" / "dfa.json")
    assert saved.alphabet == truth.alphabet and saved.equivalent(swapped_names(truth, "key", "chest")) is None


def test_a_dfa_file_of_another_domain_is_refused_before_any_stage(tmp_path):
    path = tmp_path / "dfa.json"
    make_env("building_bridge").task_dfa().save(path)
    with pytest.raises(ValueError, match="dfa_path=.*matched by name"):
        run_pipeline(tmp_path / "run", "env=blind_craftsman", f"dfa_path={path}")
    assert not (tmp_path / "run" / "dataset").exists()


def test_a_teacher_of_another_domain_is_refused(tmp_path):
    first = tmp_path / "dq"
    run_pipeline(first, "stop_after=teacher")
    with pytest.raises(ValueError, match="teacher_path=.*trained over the symbols"):
        run_pipeline(tmp_path / "bc", "env=blind_craftsman", f"teacher_path={first / 'teacher.pt'}")


@pytest.mark.parametrize("edit, message", [
    (lambda d: d["delta"][d["dead"][0]].__setitem__(0, 0), "dead states .* are not sinks"),
    (lambda d: d.update(dead=[0]), "start state 0 is dead"),
])
def test_a_dfa_file_that_is_no_task_automaton_is_refused(tmp_path, edit, message):
    data = make_env("dungeon_quest").task_dfa().to_dict()
    edit(data)
    path = tmp_path / "dfa.json"
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=message):
        DFA.load(path).check_task()
    with pytest.raises(ValueError, match=f"dfa_path=.*{message}"):
        run_pipeline(tmp_path / "run", f"dfa_path={path}")
    assert not (tmp_path / "run" / "dataset").exists()


def test_a_dataset_whose_names_are_permuted_is_refused_by_the_env(tmp_path):
    from torchrl_automaton.data import OfflineDataset, collect_dataset

    data = collect_dataset("dungeon_quest", "student", num_episodes=8, batch_size=8, seed=0)
    data.save(tmp_path / "d")
    meta = json.loads((tmp_path / "d" / "meta.json").read_text())
    meta["alphabet"][1], meta["alphabet"][2] = meta["alphabet"][2], meta["alphabet"][1]  # key ↔ chest
    (tmp_path / "d" / "meta.json").write_text(json.dumps(meta))
    OfflineDataset.load(tmp_path / "d")  # a dataset on its own may name its symbols as it likes
    with pytest.raises(ValueError, match="alphabet .*'chest', 'key'.* does not match"):
        OfflineDataset.load(tmp_path / "d", env=make_env("dungeon_quest"))
    with pytest.raises(ValueError, match="does not match"):
        run_pipeline(tmp_path / "run", f"dataset_path={tmp_path / 'd'}")
