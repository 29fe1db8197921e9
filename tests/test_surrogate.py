"""Abstractions φ_s / φ_a and the count-based transition model (paper Eq. 3 / 5)."""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from torchrl_automaton.data import collect_dataset
from torchrl_automaton.envs import make_env
from torchrl_automaton.surrogate import (
    GridCoarsening,
    GridDiscretization,
    Identity,
    PrototypeActions,
    TransitionModel,
    abstraction_from_dict,
)

# ---------------------------------------------------------------------- abstractions


@given(H=st.integers(1, 13), W=st.integers(1, 13), fr=st.integers(1, 5), fc=st.integers(1, 5))
def test_coarsening_maps_every_fine_cell_into_its_block(H, W, fr, fc):
    phi = GridCoarsening((H, W), (fr, fc))
    cells = torch.arange(H * W)
    coarse = phi(cells)
    h, w = phi.grid_shape
    assert (h, w) == (-(-H // fr), -(-W // fc)) and phi.size == h * w
    assert bool((coarse >= 0).all() & (coarse < phi.size).all())
    assert torch.equal(coarse, (cells // W // fr) * w + (cells % W) // fc)
    assert len(torch.unique(coarse)) == phi.size  # every coarse cell has a fine preimage
    # blocks hold at most fr * fc fine cells, fewer only on the last row/column
    sizes = torch.bincount(coarse, minlength=phi.size).view(h, w)
    assert int(sizes.max()) <= fr * fc and int(sizes[0, 0]) == min(fr, H) * min(fc, W)


def test_coarsening_handles_non_divisible_sizes():
    phi = GridCoarsening((9, 12), 2)
    assert phi.grid_shape == (5, 6)
    last_row = torch.arange(8 * 12, 9 * 12)
    assert bool((phi(last_row) // 6 == 4).all())
    assert torch.bincount(phi(torch.arange(108)), minlength=30).view(5, 6)[4].tolist() == [2] * 6


@settings(max_examples=50)
@given(st.lists(st.tuples(st.floats(0, 10), st.floats(0, 10)), min_size=1, max_size=30),
       st.sampled_from([(5, 5), (10, 10), (3, 7)]))
def test_discretization_is_valid_and_matches_the_continuous_env(points, shape):
    phi = GridDiscretization(shape)
    x = torch.tensor(points, dtype=torch.float32)
    cells = phi(x)
    assert bool((cells >= 0).all() & (cells < phi.size).all())
    env = make_env("dungeon_quest_continuous")
    assert torch.equal(cells, env.discretize(x, shape))


def test_discretization_of_item_centres_lands_on_the_grid_map_cells():
    env = make_env("dungeon_quest_continuous")
    grid = make_env("dungeon_quest")
    cells = GridDiscretization((10, 10))(env.dynamics.centers)
    expected = sorted(r * 10 + c for (r, c) in grid.layout.symbols)
    assert sorted(cells.tolist()) == expected


@given(st.lists(st.tuples(st.floats(-1, 1), st.floats(-1, 1)), min_size=1, max_size=20))
def test_prototype_actions_pick_the_best_aligned_direction(actions):
    phi = PrototypeActions.grid_directions()
    a = torch.tensor(actions, dtype=torch.float32)
    index = phi(a)
    assert bool((index >= 0).all() & (index < 4).all())
    dots = a @ phi.prototypes.T
    assert torch.allclose(dots.gather(1, index.view(-1, 1)).squeeze(1), dots.max(1).values)


def test_prototype_directions_follow_the_grid_action_order():
    # grid actions: 0 up (row - 1, i.e. +y on the plane), 1 down, 2 left, 3 right
    phi = PrototypeActions.grid_directions()
    assert phi(torch.tensor([[0.0, 1.0], [0.0, -1.0], [-1.0, 0.0], [1.0, 0.0]])).tolist() == [0, 1, 2, 3]
    plane = make_env("dungeon_quest_continuous")
    grid = GridDiscretization((10, 10))
    here = torch.tensor([[5.5, 4.5]])  # centre of cell (row 5, col 5)
    for a, (dr, dc) in enumerate(((-1, 0), (1, 0), (0, -1), (0, 1))):
        step = phi.prototypes[a:a + 1]
        moved = plane.next_position(plane.next_position(here, step), step)  # two half-cell steps
        before, after = int(grid(here)), int(grid(moved))
        assert (after // 10 - before // 10, after % 10 - before % 10) == (dr, dc)


@pytest.mark.parametrize("phi", [Identity(6, (2, 3)), GridCoarsening((10, 10), (2, 3)),
                                 GridDiscretization((4, 4), (1.0, 2.0), (5.0, 6.0)),
                                 PrototypeActions([[1.0, 0.0], [0.0, 1.0]])])
def test_abstractions_round_trip_through_dicts(phi):
    again = abstraction_from_dict(phi.to_dict())
    assert again == phi and again.size == phi.size and repr(again) == repr(phi)


def test_abstractions_reject_bad_input():
    with pytest.raises(TypeError, match="integer tensor"):
        Identity(4)(torch.tensor([0.5]))
    with pytest.raises(ValueError, match=r"must lie in \[0, 100\)"):
        GridCoarsening((10, 10), 2)(torch.tensor([100]))
    with pytest.raises(ValueError, match="factor must be >= 1"):
        GridCoarsening((10, 10), 0)
    with pytest.raises(TypeError, match="float tensor"):
        GridDiscretization((5, 5))(torch.tensor([[1, 2]]))
    with pytest.raises(ValueError, match="trailing dimension of 2"):
        GridDiscretization((5, 5))(torch.zeros(3))
    with pytest.raises(ValueError, match="high .* must exceed low"):
        GridDiscretization((5, 5), (0.0, 0.0), (0.0, 1.0))
    with pytest.raises(ValueError, match="trailing dimension of 2"):
        PrototypeActions.grid_directions()(torch.zeros(3, 3))
    with pytest.raises(ValueError, match="grid_shape"):
        Identity(5, (2, 3))
    with pytest.raises(ValueError, match="'kind'"):
        abstraction_from_dict({"kind": "nope"})


# ---------------------------------------------------------------------- transition model

_transitions = st.integers(1, 6).flatmap(lambda S: st.integers(1, 3).flatmap(lambda A: st.tuples(
    st.just(S), st.just(A),
    st.lists(st.tuples(st.integers(0, S - 1), st.integers(0, A - 1), st.integers(0, S - 1), st.integers(0, 2)),
             max_size=60))))


@settings(max_examples=60)
@given(_transitions, st.sampled_from([0.0, 0.5, 2.0]), st.sampled_from(["all", "observed"]))
def test_counts_and_probabilities_invariants(data, alpha, support):
    S, A, rows = data
    t = torch.tensor(rows, dtype=torch.long).view(-1, 4)
    model = TransitionModel.from_transitions(t[:, 0], t[:, 1], t[:, 2], t[:, 3], torch.tensor([0]), S, A,
                                             ("none", "a", "b"), alpha=alpha, support=support)
    assert model.num_transitions == len(rows) == int(model.counts.sum())
    for s, a, s2, lab in set(rows):
        assert int(model.label_counts[s, a, s2, lab]) == rows.count((s, a, s2, lab))
    p = model.probabilities()
    assert torch.allclose(p.sum(-1), torch.ones(S, A, dtype=torch.float64))
    assert bool((p >= 0).all())
    # Eq. 3: (N + α) / Σ_x (N + α) over the support, checked pair by pair
    mask = model.support_mask()
    for s in range(S):
        for a in range(A):
            n = model.counts[s, a].double()
            denom = float(n.sum()) + alpha * int(mask[s].sum())
            if denom == 0:
                assert float(p[s, a, s]) == 1.0
            else:
                assert torch.allclose(p[s, a], (n + alpha * mask[s]) / denom)
    lp = model.label_probabilities()
    assert torch.allclose(lp.sum(-1), torch.ones(S, A, S, dtype=torch.float64))
    assert bool((lp[model.counts == 0][:, 0] == 1).all())


def test_observed_support_only_smooths_over_successors_seen_from_the_state():
    # from state 0: action 0 went to 1, action 1 went to 2; state 3 never reached from 0
    model = TransitionModel.from_transitions(torch.tensor([0, 0]), torch.tensor([0, 1]), torch.tensor([1, 2]),
                                             torch.tensor([0, 0]), torch.tensor([0]), 4, 3, ("none",),
                                             alpha=1.0, support="observed")
    assert model.probabilities()[0, 0].tolist() == [0.0, 2 / 3, 1 / 3, 0.0]
    assert model.probabilities()[0, 2].tolist() == [0.0, 0.5, 0.5, 0.0]  # unvisited pair, smoothed
    assert model.probabilities()[3, 0].tolist() == [0.0, 0.0, 0.0, 1.0]  # never left: self-loop
    full = model.with_smoothing(support="all")
    assert full.probabilities()[0, 0].tolist() == [1 / 5, 2 / 5, 1 / 5, 1 / 5]
    assert full.probabilities()[3, 0].tolist() == [0.25] * 4


def test_label_statistics_follow_the_data():
    model = TransitionModel.from_transitions(torch.tensor([0, 0, 0, 0]), torch.tensor([0, 0, 0, 0]),
                                             torch.tensor([1, 1, 1, 1]), torch.tensor([2, 2, 2, 0]),
                                             torch.tensor([0]), 2, 1, ("none", "a", "b"))
    assert model.label_probabilities()[0, 0, 1].tolist() == [0.25, 0.0, 0.75]
    assert model.label_probabilities()[0, 0, 0].tolist() == [1.0, 0.0, 0.0]


def test_model_from_a_dataset_counts_every_step_once():
    data = collect_dataset("dungeon_quest", num_episodes=60, batch_size=60, seed=2)
    fine = TransitionModel.from_dataset(data)
    coarse = TransitionModel.from_dataset(data, GridCoarsening((10, 10), 2))
    assert fine.num_transitions == coarse.num_transitions == data.num_steps
    assert int(fine.start_counts.sum()) == 60 and int(fine.start_counts[0]) == 60
    # coarsening is a sum of fine counts over blocks
    phi = GridCoarsening((10, 10), 2)
    summed = torch.zeros(25, 4, 25, dtype=torch.long)
    s, s2 = phi(torch.arange(100)).view(-1, 1), phi(torch.arange(100)).view(1, -1)
    for a in range(4):
        summed[:, a].index_put_((s.expand(100, 100).reshape(-1), s2.expand(100, 100).reshape(-1)),
                                fine.counts[:, a].reshape(-1), accumulate=True)
    assert torch.equal(summed, coarse.counts)
    assert coarse.state_abstraction() == phi and coarse.info["dataset"]["episodes"] == 60


def test_saved_and_reloaded_dataset_gives_identical_counts(tmp_path):
    data = collect_dataset("dungeon_quest", num_episodes=100, batch_size=50, seed=1)
    data.save(tmp_path / "d")
    from torchrl_automaton.data import OfflineDataset

    again = OfflineDataset.load(tmp_path / "d")
    phi = GridCoarsening((10, 10), 2)
    a, b = TransitionModel.from_dataset(data, phi), TransitionModel.from_dataset(again, phi)
    assert torch.equal(a.label_counts, b.label_counts) and torch.equal(a.start_counts, b.start_counts)


def test_continuous_dataset_needs_and_uses_abstractions():
    data = collect_dataset("dungeon_quest_continuous", num_episodes=20, batch_size=20, seed=0)
    with pytest.raises(ValueError, match="state_abstraction"):
        TransitionModel.from_dataset(data)
    with pytest.raises(ValueError, match="action_abstraction"):
        TransitionModel.from_dataset(data, GridDiscretization((5, 5)))
    model = TransitionModel.from_dataset(data, GridDiscretization((5, 5)), PrototypeActions.grid_directions())
    assert (model.num_states, model.num_actions, model.grid_shape) == (25, 4, (5, 5))
    assert model.num_transitions == data.num_steps


def test_model_save_load_round_trip_and_corrupt_files(tmp_path):
    data = collect_dataset("dungeon_quest", "teacher", num_episodes=30, batch_size=30)
    model = TransitionModel.from_dataset(data, alpha=0.5, support="all")
    model.save(tmp_path / "m.pt")
    again = TransitionModel.load(tmp_path / "m.pt")
    assert torch.equal(again.label_counts, model.label_counts) and torch.equal(again.start_counts, model.start_counts)
    assert (again.alpha, again.support, again.grid_shape, again.info) == (0.5, "all", (5, 5), model.info)
    assert torch.equal(again.probabilities(), model.probabilities())
    with pytest.raises(ValueError, match="transition model file .* does not exist"):
        TransitionModel.load(tmp_path / "missing.pt")
    (tmp_path / "bad.pt").write_bytes(b"garbage" * 10)
    with pytest.raises(ValueError, match="not a readable transition model file"):
        TransitionModel.load(tmp_path / "bad.pt")
    blob = (tmp_path / "m.pt").read_bytes()
    (tmp_path / "cut.pt").write_bytes(blob[: len(blob) // 2])
    with pytest.raises(ValueError, match="not a readable transition model file"):
        TransitionModel.load(tmp_path / "cut.pt")
    torch.save({"format": "other"}, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="not a transition model file"):
        TransitionModel.load(tmp_path / "other.pt")
    torch.save({"format": "torchrl_automaton.transition_model", "version": 1, "label_counts": torch.zeros(2)},
               tmp_path / "short.pt")
    with pytest.raises(ValueError, match="corrupt transition model file"):
        TransitionModel.load(tmp_path / "short.pt")


def test_model_rejects_bad_arguments():
    counts = torch.ones(2, 1, 2, 1, dtype=torch.long)
    start = torch.tensor([1, 0])
    with pytest.raises(ValueError, match="alpha must be a finite number >= 0"):
        TransitionModel(counts, start, ("none",), alpha=-1.0)
    with pytest.raises(TypeError, match="alpha must be a real number"):
        TransitionModel(counts, start, ("none",), alpha="1")
    with pytest.raises(ValueError, match="support must be one of"):
        TransitionModel(counts, start, ("none",), support="some")
    with pytest.raises(ValueError, match="alphabet must name the 1"):
        TransitionModel(counts, start, ("none", "a"))
    with pytest.raises(ValueError, match="at least one episode start"):
        TransitionModel(counts, torch.tensor([0, 0]), ("none",))
    with pytest.raises(TypeError, match="int64"):
        TransitionModel(counts.float(), start, ("none",))
    with pytest.raises(ValueError, match=r"labels must lie in \[0, 1\)"):
        TransitionModel.from_transitions(torch.tensor([0]), torch.tensor([0]), torch.tensor([0]),
                                         torch.tensor([3]), torch.tensor([0]), 2, 1, ("none",))
    with pytest.raises(ValueError, match="one entry per transition"):
        TransitionModel.from_transitions(torch.tensor([0, 1]), torch.tensor([0]), torch.tensor([0]),
                                         torch.tensor([0]), torch.tensor([0]), 2, 1, ("none",))
