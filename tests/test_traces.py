import pytest
import torch
from hypothesis import given
from hypothesis import strategies as st

from torchrl_automaton.automata import DFA, EpisodeEnd, Output, episode_traces, rpni

N, A, D = int(Output.NEUTRAL), int(Output.ACCEPT), int(Output.DEAD)
S, F, T = int(EpisodeEnd.SUCCESS), int(EpisodeEnd.FAILURE), int(EpisodeEnd.TIMEOUT)


def test_drops_symbol_zero_labels_every_prefix_and_ignores_padding():
    labels = torch.tensor([[0, 1, 0, 2, 9], [2, 0, 0, 0, 0], [0, 3, 3, 0, 1]])
    out = episode_traces(labels, torch.tensor([4, 1, 5]), torch.tensor([S, F, T]))
    assert out == [([1, 2], [N, N, A]), ([2], [N, D]), ([3, 3, 1], [N, N, N, N])]


@given(st.lists(st.tuples(st.lists(st.integers(0, 3), max_size=10), st.sampled_from([S, F, T])), min_size=1,
                max_size=8))
def test_sequences_are_the_nonzero_labels_in_order(episodes):
    horizon = max(len(seq) for seq, _ in episodes)
    labels = torch.zeros(len(episodes), max(horizon, 1), dtype=torch.long)
    for i, (seq, _) in enumerate(episodes):
        labels[i, :len(seq)] = torch.tensor(seq, dtype=torch.long)
    lengths = torch.tensor([len(seq) for seq, _ in episodes])
    ends = torch.tensor([end for _, end in episodes])
    for (seq, end), (trace, outputs) in zip(episodes, episode_traces(labels, lengths, ends)):
        assert trace == [a for a in seq if a != 0]
        assert outputs[:-1] == [N] * len(trace)
        assert outputs[-1] == {S: A, F: D, T: N}[end]


def test_collapse_repeats_merges_runs_when_data_allows():
    labels = torch.tensor([[1, 1, 0, 1, 2, 0], [0, 2, 0, 0, 0, 0]])
    out = episode_traces(labels, torch.tensor([6, 2]), torch.tensor([S, F]), collapse_repeats=True)
    assert out == [([1, 2], [N, N, A]), ([2], [N, D])]


def test_collapse_repeats_is_refused_within_one_episode():
    # two pieces of wood are needed: "w" is neutral but "w w" accepts
    labels = torch.tensor([[1, 1]])
    with pytest.raises(ValueError, match="collapse_repeats is refuted by episode 0"):
        episode_traces(labels, torch.tensor([2]), torch.tensor([S]), collapse_repeats=True)


def test_collapse_repeats_is_refused_across_episodes():
    # "w f" fails but "w w f" succeeds: counting matters, so collapsing would lose the task
    labels = torch.tensor([[1, 2, 0], [1, 1, 2]])
    with pytest.raises(ValueError, match="collapse_repeats is refuted by the data"):
        episode_traces(labels, torch.tensor([2, 3]), torch.tensor([F, S]), collapse_repeats=True)


def test_raw_conflicts_are_reported_as_data_conflicts():
    labels = torch.tensor([[1, 2], [1, 2]])
    samples = episode_traces(labels, torch.tensor([2, 2]), torch.tensor([S, F]))
    with pytest.raises(ValueError, match="conflicting labels for prefix"):
        rpni(samples)
    with pytest.raises(ValueError, match="conflicting labels") as err:
        episode_traces(labels, torch.tensor([2, 2]), torch.tensor([S, F]), collapse_repeats=True)
    assert "collapse_repeats" not in str(err.value)


def test_traces_feed_rpni_and_recover_an_ordered_task():
    # a then b succeeds; b first fails; label 0 is noise everywhere
    task = DFA.from_transitions(4, ("none", "a", "b"), {(0, 1): 1, (0, 2): 3, (1, 2): 2}, accepting=[2], dead=[3])
    g = torch.Generator().manual_seed(0)
    labels = torch.randint(3, (400, 12), generator=g) * (torch.rand(400, 12, generator=g) < 0.3)
    states = task.run(labels, return_all=True)[:, 1:]
    terminal = task.accepting[states] | task.dead[states]
    first = torch.where(terminal.any(1), terminal.float().argmax(1) + 1, torch.full((400,), 12))
    final = states.gather(1, (first - 1).unsqueeze(1)).squeeze(1)
    ends = torch.where(task.accepting[final], S, torch.where(task.dead[final], F, T))
    learned = rpni(episode_traces(labels, first, ends), alphabet_size=3, alphabet=task.alphabet)
    assert learned.equivalent(task) is None


@pytest.mark.parametrize("args, error, match", [
    ((torch.zeros(2, 3), torch.tensor([1, 1]), torch.tensor([0, 0])), TypeError, "labels must be an integer"),
    ((torch.zeros(2, dtype=torch.long), torch.tensor([1, 1]), torch.tensor([0, 0])), ValueError, "labels must have 2"),
    ((torch.zeros(2, 3, dtype=torch.long), torch.tensor([1]), torch.tensor([0, 0])),
     ValueError, "one entry per episode"),
    ((torch.zeros(2, 3, dtype=torch.long), torch.tensor([1, 4]), torch.tensor([0, 0])),
     ValueError, r"lengths must lie in \[0, 3\]"),
    ((torch.zeros(2, 3, dtype=torch.long), torch.tensor([1, 1]), torch.tensor([0, 3])),
     ValueError, "EpisodeEnd values"),
    ((-torch.ones(1, 3, dtype=torch.long), torch.tensor([1]), torch.tensor([0])), ValueError, "non-negative"),
    (([[0]], torch.tensor([1]), torch.tensor([0])), TypeError, "labels must be a torch.Tensor"),
])
def test_bad_input(args, error, match):
    with pytest.raises(error, match=match):
        episode_traces(*args)
