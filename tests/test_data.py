"""Offline datasets: collection, behaviour policies, storage, validation, traces."""

from __future__ import annotations

import json

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from tensordict import MemoryMappedTensor

from torchrl_automaton.automata import EpisodeEnd, episode_traces, rpni
from torchrl_automaton.data import (
    DEFAULT_NUM_EPISODES,
    BehaviourConfig,
    GridSubgoalExplorer,
    OfflineDataset,
    UniformPolicy,
    collect,
    collect_dataset,
    subgoal_explorer,
)
from torchrl_automaton.data.collect import main as collect_main
from torchrl_automaton.envs import make_env


@pytest.fixture(scope="module")
def teacher_data():
    return collect_dataset("dungeon_quest", "teacher", num_episodes=300, batch_size=64, seed=0)


def _replay(env, data, index):
    """Re-run one episode's actions through the env's exact dynamics."""
    dyn = env.dynamics
    ep = data.episode(index)
    pos = ep["position"][:1].clone()
    task = torch.zeros(1, dtype=torch.long)
    elapsed = torch.zeros(1, dtype=torch.long)
    positions, labels = [], []
    out = None
    for action in ep["action"]:
        out = dyn.transition(pos, task, elapsed, action.view(1))
        positions.append(int(out.position))
        labels.append(int(out.label))
        pos, task, elapsed = out.position, out.task_state, out.elapsed
    if bool(out.success):
        end = EpisodeEnd.SUCCESS
    else:
        end = EpisodeEnd.FAILURE if bool(out.terminated) else EpisodeEnd.TIMEOUT
    return positions, labels, end, bool(out.terminated | out.truncated)


def test_episodes_are_exact_replays_of_the_env(teacher_data):
    env = make_env("dungeon_quest", "teacher")
    assert teacher_data.num_episodes == 300
    for i in range(0, 300, 7):
        positions, labels, end, done = _replay(env, teacher_data, i)
        ep = teacher_data.episode(i)
        assert positions == ep["next", "position"].tolist()
        assert labels == ep["label"].tolist()
        assert int(teacher_data.ends[i]) == end
        assert done  # the recorded episode ends exactly where the env said done


def test_steps_chain_inside_episodes_and_start_at_the_start_cell(teacher_data):
    ids = teacher_data.episode_ids()
    same = ids[1:] == ids[:-1]
    nxt, pos = teacher_data.steps["next", "position"], teacher_data.steps["position"]
    assert torch.equal(nxt[:-1][same], pos[1:][same])
    env = make_env("dungeon_quest", "teacher")
    assert bool((teacher_data.start_positions() == env.dynamics.start).all())


def test_same_seed_same_dataset_and_other_seed_differs():
    a = collect_dataset("officeworld", "teacher", num_episodes=80, batch_size=16, seed=5)
    b = collect_dataset("officeworld", "teacher", num_episodes=80, batch_size=16, seed=5)
    c = collect_dataset("officeworld", "teacher", num_episodes=80, batch_size=16, seed=6)
    assert (a.steps == b.steps).all() and (a.episodes == b.episodes).all()
    assert a.num_steps != c.num_steps or not bool((a.steps["action"] == c.steps["action"]).all())


def test_random_start_is_seeded_too():
    env = lambda: make_env("dungeon_quest", "teacher", batch_size=[8], random_start=True)  # noqa: E731
    a, b = collect(env(), 20, seed=1), collect(env(), 20, seed=1)
    assert torch.equal(a.start_positions(), b.start_positions())
    assert len(torch.unique(a.start_positions())) > 1


def test_explorer_fraction_is_exact_and_drives_successes():
    uniform = collect_dataset("dungeon_quest", num_episodes=300, batch_size=300, seed=0,
                              behaviour=BehaviourConfig(explorer_fraction=0.0))
    guided = collect_dataset("dungeon_quest", num_episodes=300, batch_size=300, seed=0,
                             behaviour=BehaviourConfig(explorer_fraction=1.0))
    mixed = collect_dataset("dungeon_quest", num_episodes=301, batch_size=64, seed=0,
                            behaviour=BehaviourConfig(explorer_fraction=0.5))
    assert int(uniform.episodes["explorer"].sum()) == 0 and int(guided.episodes["explorer"].sum()) == 300
    assert int(mixed.episodes["explorer"].sum()) == 151
    assert uniform.summary().successes <= 2
    assert guided.summary().successes >= 20


def test_grid_explorer_walks_shortest_paths():
    env = make_env("dungeon_quest")
    nxt = env.transition_table()
    explorer = subgoal_explorer(env, epsilon=0.0)
    assert isinstance(explorer, GridSubgoalExplorer)
    g = torch.Generator().manual_seed(0)
    free = torch.tensor(sorted(r * 10 + c for r, c in env.layout.reachable()))
    explorer.begin(torch.ones(len(free), dtype=torch.bool), g)
    target_cells = explorer.targets[explorer.target]
    dist = explorer.distance[explorer.target, free]
    pos = free.clone()
    arrived_at = torch.full_like(pos, -1)
    for t in range(int(dist.max()) + 1):
        reached = (pos == target_cells) & (arrived_at < 0)
        arrived_at[reached] = t
        pos = nxt[pos, explorer(pos, g)]
    assert torch.equal(arrived_at, dist)


def test_continuous_dataset_stores_float_positions_and_actions():
    data = collect_dataset("dungeon_quest_continuous", num_episodes=40, batch_size=40, seed=0,
                           behaviour=BehaviourConfig(explorer_fraction=1.0, epsilon=0.0))
    assert data.steps["position"].shape == (data.num_steps, 2)
    assert data.steps["action"].dtype == torch.float32
    assert float(data.steps["action"].abs().max()) <= 1.0
    assert data.meta["action"] == {"kind": "box", "shape": [2]}
    # the explorer heads for the discs, so events happen; dragon ends most episodes
    hist = data.summary().label_histogram
    assert hist["key"] > 0 and hist["dragon"] > 0


def test_one_hot_actions_are_stored_as_indices():
    env = make_env("dungeon_quest", "teacher", batch_size=[8], action_one_hot=True)
    data = collect(env, 16, seed=0)
    assert data.steps["action"].dtype == torch.long and data.steps["action"].ndim == 1
    data.check_env(make_env("dungeon_quest", "teacher"))  # index and one-hot envs are compatible


def test_observations_are_stored_on_request():
    env = make_env("dungeon_quest", "teacher", batch_size=[4])
    data = collect(env, 8, seed=0, observation=True)
    assert torch.equal(data.steps["observation"], env.dynamics.observe(data.steps["position"]))
    assert torch.equal(data.steps["next", "observation"], env.dynamics.observe(data.steps["next", "position"]))


def test_summary_counts_are_consistent(teacher_data):
    s = teacher_data.summary()
    assert s.successes + s.failures + s.timeouts == s.episodes == 300
    assert sum(s.label_histogram.values()) == s.steps == teacher_data.num_steps
    assert "time-outs" in str(s) and f"{s.episodes:,}" in str(s)


def test_save_and_load_round_trip(tmp_path, teacher_data):
    teacher_data.save(tmp_path / "d")
    again = OfflineDataset.load(tmp_path / "d", env=make_env("dungeon_quest", "teacher"))
    # mapped, not read into memory
    assert all(isinstance(t, MemoryMappedTensor) for t in again.steps.values(True, True))
    assert (again.steps == teacher_data.steps).all() and (again.episodes == teacher_data.episodes).all()
    assert again.meta == teacher_data.meta
    saved = json.loads((tmp_path / "d" / "summary.json").read_text())
    assert saved["successes"] == teacher_data.summary().successes
    teacher_data.save(tmp_path / "d")  # replacing a dataset is allowed
    assert OfflineDataset.load(tmp_path / "d").num_episodes == 300
    assert not [p for p in tmp_path.iterdir() if p.name != "d"]  # no temporary folders left


def test_save_refuses_to_replace_a_foreign_folder(tmp_path, teacher_data):
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "notes.txt").write_text("mine")
    with pytest.raises(ValueError, match="holds no dataset"):
        teacher_data.save(tmp_path / "x")
    assert (tmp_path / "x" / "notes.txt").read_text() == "mine"


def test_load_against_a_mismatched_env_names_the_mismatch(tmp_path, teacher_data):
    teacher_data.save(tmp_path / "d")
    with pytest.raises(ValueError, match="alphabet"):
        OfflineDataset.load(tmp_path / "d", env=make_env("officeworld", "teacher"))
    with pytest.raises(ValueError, match="position"):
        OfflineDataset.load(tmp_path / "d", env=make_env("dungeon_quest", "student"))
    with pytest.raises(ValueError, match="position"):
        OfflineDataset.load(tmp_path / "d", env=make_env("dungeon_quest_continuous"))


def test_corrupt_or_foreign_files_raise_clear_errors(tmp_path, teacher_data):
    with pytest.raises(ValueError, match="no dataset folder"):
        OfflineDataset.load(tmp_path / "missing")
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="no meta.json"):
        OfflineDataset.load(tmp_path / "empty")
    path = tmp_path / "d"
    teacher_data.save(path)
    meta = json.loads((path / "meta.json").read_text())

    (path / "meta.json").write_text("{not json")
    with pytest.raises(ValueError, match="corrupt dataset metadata"):
        OfflineDataset.load(path)
    (path / "meta.json").write_text(json.dumps(meta | {"version": 99}))
    with pytest.raises(ValueError, match="version 99"):
        OfflineDataset.load(path)
    (path / "meta.json").write_text(json.dumps(meta | {"format": "other"}))
    with pytest.raises(ValueError, match="not offline dataset metadata"):
        OfflineDataset.load(path)
    (path / "meta.json").write_text(json.dumps(meta | {"alphabet": ["none", "key"]}))
    with pytest.raises(ValueError, match="corrupt dataset .*labels must lie in"):
        OfflineDataset.load(path)
    (path / "meta.json").write_text(json.dumps(meta))

    label_file = path / "data" / "steps" / "label.memmap"
    good = label_file.read_bytes()
    label_file.write_bytes(good[:100])
    with pytest.raises(ValueError, match="label.memmap has 100 bytes"):
        OfflineDataset.load(path)
    other = (int.from_bytes(good[-8:], "little") + 1) % 5
    label_file.write_bytes(good[:-8] + other.to_bytes(8, "little"))  # same size, one label changed
    with pytest.raises(ValueError, match="label.memmap fails its SHA-256"):
        OfflineDataset.load(path)
    label_file.write_bytes(good[:-8] + (99).to_bytes(8, "little"))
    with pytest.raises(ValueError, match="labels must lie in"):  # without hashing, validation catches it
        OfflineDataset.load(path, verify=False)
    label_file.unlink()
    with pytest.raises(ValueError, match="label.memmap is missing"):
        OfflineDataset.load(path)


def test_inconsistent_episode_table_is_rejected(teacher_data):
    episodes = teacher_data.episodes.clone()
    episodes["length"][0] += 1
    with pytest.raises(ValueError, match="lengths sum to"):
        OfflineDataset(teacher_data.steps, episodes, teacher_data.meta)
    episodes = teacher_data.episodes.clone()
    episodes["end"][3] = 7
    with pytest.raises(ValueError, match="EpisodeEnd"):
        OfflineDataset(teacher_data.steps, episodes, teacher_data.meta)


def test_traces_are_episode_traces_of_the_padded_labels(teacher_data):
    labels = teacher_data.padded("label")
    assert labels.shape == (300, int(teacher_data.lengths.max()))
    expected = episode_traces(labels, teacher_data.lengths.clone(), teacher_data.ends.clone())
    assert teacher_data.traces() == expected
    for i in (0, 17, 299):
        seq, _ = expected[i]
        assert seq == [x for x in teacher_data.episode(i)["label"].tolist() if x]


def test_rpni_recovers_the_dungeon_quest_dfa_from_a_default_size_dataset():
    data = collect_dataset("dungeon_quest", num_episodes=DEFAULT_NUM_EPISODES, seed=0)
    dfa = rpni(data.traces(), alphabet_size=len(data.alphabet), alphabet=data.alphabet)
    assert dfa.equivalent(make_env("dungeon_quest").task_dfa()) is None


def test_rpni_fails_from_uniform_random_data_of_the_same_size():
    # the explorer is what makes the default size enough: without it no episode succeeds
    data = collect_dataset("dungeon_quest", num_episodes=500, batch_size=500, seed=0,
                           behaviour=BehaviourConfig(explorer_fraction=0.0))
    dfa = rpni(data.traces(), alphabet_size=len(data.alphabet), alphabet=data.alphabet)
    assert dfa.equivalent(make_env("dungeon_quest").task_dfa()) is not None


@settings(max_examples=15, deadline=None)
@given(num=st.integers(1, 40), rows=st.integers(1, 16), limit=st.integers(1, 12), seed=st.integers(0, 1000))
def test_collection_invariants(num, rows, limit, seed):
    env = make_env("dungeon_quest", "teacher", batch_size=[rows], time_limit=limit)
    data = collect(env, num, seed=seed)
    lengths, ends = data.lengths, data.ends
    assert data.num_episodes == num and int(lengths.sum()) == data.num_steps
    assert bool((lengths >= 1).all() & (lengths <= limit).all())
    assert bool((lengths[ends == EpisodeEnd.TIMEOUT] == limit).all())
    ids = data.episode_ids()
    same = ids[1:] == ids[:-1]
    assert torch.equal(data.steps["next", "position"][:-1][same], data.steps["position"][1:][same])


def test_bad_arguments_raise():
    env = make_env("dungeon_quest", "teacher", batch_size=[2])
    with pytest.raises(ValueError, match="num_episodes must be >= 1"):
        collect(env, 0)
    with pytest.raises(TypeError, match="num_episodes must be an int"):
        collect(env, True)
    with pytest.raises(TypeError, match="behaviour must be a BehaviourConfig"):
        collect(env, 2, {"explorer_fraction": 0.5})
    with pytest.raises(ValueError, match="explorer_fraction must lie in"):
        BehaviourConfig(explorer_fraction=-0.1)
    with pytest.raises(ValueError, match="unknown behaviour config keys"):
        BehaviourConfig.from_dict({"ratio": 0.5})
    with pytest.raises(ValueError, match="1-d batch size"):
        collect(make_env("dungeon_quest", "teacher", batch_size=[2, 2]), 2)
    with pytest.raises(TypeError, match="action_spec must be"):
        UniformPolicy(env.observation_spec["observation"].clone().to(torch.long))
    with pytest.raises(ValueError, match="episode index must lie"):
        collect(env, 2).episode(5)


def test_command_line_prints_and_saves(tmp_path, capsys):
    assert collect_main(["dungeon_quest", "--role", "teacher", "--episodes", "20", "--batch-size", "8",
                         "--out", str(tmp_path / "d")]) == 0
    out = capsys.readouterr().out
    assert "successes" in out and "wrote 20 episodes" in out
    assert OfflineDataset.load(tmp_path / "d").num_episodes == 20


def test_explorer_steps_stay_off_other_labelled_cells():
    """Greedy and random steps alike enter a labelled cell only if it is the target or the cell
    just reached, so an OfficeWorld explorer dies only when it heads for a plant."""
    env = make_env("officeworld")
    nxt, lab = env.transition_table(), env.label_table()
    labelled = torch.zeros(env.num_cells, dtype=torch.bool)
    labelled[nxt[lab != 0]] = True
    for epsilon in (0.0, 1.0):
        explorer = subgoal_explorer(env, epsilon=epsilon)
        g = torch.Generator().manual_seed(1)
        free = torch.tensor(sorted(r * 12 + c for r, c in env.layout.reachable()))
        pos = free[torch.randint(len(free), (512,), generator=g)]
        explorer.begin(torch.ones(512, dtype=torch.bool), g)
        for _ in range(60):
            target, previous = explorer.targets[explorer.target].clone(), explorer.previous.clone()
            arrived = pos == target
            new = nxt[pos, explorer(pos, g)]
            # a row that just arrived re-targets inside the call; its previous target is `target`
            allowed = ~labelled[new] | (new == explorer.targets[explorer.target]) | (new == previous) \
                | (arrived & (new == target))
            assert bool(allowed.all())
            pos = new


def test_explorer_draws_each_symbol_equally_often():
    env = make_env("officeworld")
    nxt, lab = env.transition_table(), env.label_table()
    symbol_of = torch.zeros(env.num_cells, dtype=torch.long)
    symbol_of[nxt[lab != 0]] = lab[lab != 0]
    explorer = subgoal_explorer(env)
    g = torch.Generator().manual_seed(0)
    explorer.begin(torch.ones(40_000, dtype=torch.bool), g)
    symbols = len(env.alphabet)
    share = torch.bincount(symbol_of[explorer.targets[explorer.target]], minlength=symbols)[1:].float() / 40_000
    assert torch.allclose(share, torch.full((symbols - 1,), 1 / (symbols - 1)), atol=0.01)


def test_officeworld_dataset_holds_successes():
    # coffee → mail → office with six plants around: the explorer makes successes occur
    data = collect_dataset("officeworld", num_episodes=2000, seed=0)
    assert data.summary().successes >= 20
