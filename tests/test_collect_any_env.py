"""Collection from an env that is not one of the built-in domains: the count-based novelty
explorer, a user's policy, and the errors that say what such an env lacks."""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from tensordict import TensorDict
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from torchrl_automaton.automata import EpisodeEnd
from torchrl_automaton.data import BehaviourConfig, NoveltyExplorer, collect, collect_dataset


class Corridor(EnvBase):
    """A user's env written against the protocol only: cells 0 … n−1, action 0 left, 1 right.
    Entering the last cell emits ``flag``; coming back into cell 0 emits ``home``, and succeeds
    once the flag was seen (a non-Markovian task)."""

    alphabet = ("none", "flag", "home")

    def __init__(self, length: int = 20, time_limit: int = 60, batch: int = 4, continuous_position: bool = False):
        super().__init__(batch_size=[batch])
        self.length, self.time_limit = length, time_limit
        position = (Unbounded(shape=(batch,), dtype=torch.float32) if continuous_position
                    else Categorical(length, shape=(batch,), dtype=torch.long))
        # the state is observed too, so that TorchRL carries it from step to step
        state = {"cell": Categorical(length, shape=(batch,), dtype=torch.long),
                 "flag": Categorical(2, shape=(batch,), dtype=torch.bool),
                 "age": Bounded(0, time_limit, shape=(batch,), dtype=torch.long)}
        self.observation_spec = Composite(
            position=position, observation=Unbounded(shape=(batch, 1)),
            label=Categorical(3, shape=(batch,), dtype=torch.long),
            success=Categorical(2, shape=(batch,), dtype=torch.bool), **state, shape=(batch,))
        self.state_spec = Composite({k: v.clone() for k, v in state.items()}, shape=(batch,))
        self.action_spec = Categorical(2, shape=(batch,), dtype=torch.long)
        self.reward_spec = Unbounded(shape=(batch, 1))

    def _observe(self, cell, flag, age, label, success):
        position = cell.float() if self.observation_spec["position"].dtype.is_floating_point else cell
        return TensorDict({"position": position, "observation": cell.float().unsqueeze(-1) / self.length,
                           "label": label, "success": success, "cell": cell, "flag": flag, "age": age},
                          batch_size=self.batch_size)

    def _reset(self, tensordict=None, **kwargs):  # TorchRL keeps the rows that are not reset
        zeros = torch.zeros(self.batch_size, dtype=torch.long)
        return self._observe(zeros, zeros.bool(), zeros, zeros, zeros.bool())

    def _step(self, tensordict):
        cell, flag, age = tensordict["cell"], tensordict["flag"], tensordict["age"] + 1
        step = torch.where(tensordict["action"] == 1, 1, -1)
        after = (cell + step).clamp(0, self.length - 1)
        label = torch.where((after == self.length - 1) & (cell != after), 1,
                            torch.where((after == 0) & (cell != after), 2, 0))
        success = (label == 2) & flag
        flag = flag | (label == 1)
        out = self._observe(after, flag, age, label, success)
        truncated = (age >= self.time_limit) & ~success
        out.update({"reward": success.float().unsqueeze(-1), "terminated": success.unsqueeze(-1),
                    "truncated": truncated.unsqueeze(-1), "done": (success | truncated).unsqueeze(-1)})
        return out

    def _set_seed(self, seed):
        return seed


def cells_visited(data) -> int:
    return int(torch.unique(data.steps["next", "position"]).numel())


def test_the_novelty_explorer_covers_more_of_a_users_env_than_uniform_actions():
    explored = collect(Corridor(40, 100), 16, BehaviourConfig(explorer_fraction=1.0, epsilon=0.0), seed=0)
    uniform = collect(Corridor(40, 100), 16, BehaviourConfig(explorer_fraction=0.0), seed=0)
    assert int(explored.episodes["explorer"].sum()) == 16 and int(uniform.episodes["explorer"].sum()) == 0
    # a random walk of 100 steps rarely gets 40 cells down the corridor (its spread is ~10); the
    # explorer walks towards the less visited cell, to the end and, after the flag, back home
    assert cells_visited(explored) == 40 > cells_visited(uniform)
    assert int((explored.episodes["end"] == int(EpisodeEnd.SUCCESS)).sum()) > 0
    assert int((uniform.episodes["end"] == int(EpisodeEnd.SUCCESS)).sum()) == 0
    again = collect(Corridor(40, 100), 16, BehaviourConfig(explorer_fraction=1.0, epsilon=0.0), seed=0)
    assert torch.equal(again.steps["action"], explored.steps["action"])  # seeded


@settings(max_examples=20, deadline=None)
@given(st.integers(1, 6), st.integers(0, 10**6))
def test_without_epsilon_every_action_is_tried_before_one_is_repeated(num_actions, seed):
    explorer = NoveltyExplorer(num_positions=1, num_symbols=2, num_actions=num_actions, epsilon=0.0)
    gen = torch.Generator().manual_seed(seed)
    explorer.begin(torch.ones(1, dtype=torch.bool), gen)
    taken = []
    for _ in range(num_actions):
        action = explorer(torch.tensor([0]), gen)
        explorer.observe(torch.tensor([0]), action, torch.tensor([0]), torch.tensor([0]))
        taken.append(int(action))
    assert sorted(taken) == list(range(num_actions))


def test_the_least_visited_successor_wins_and_an_event_starts_a_new_context():
    # from 1: action 0 led to 0 (visited twice in context 0), action 1 to 2 (once)
    explorer = NoveltyExplorer(num_positions=3, num_symbols=3, num_actions=2, epsilon=0.0)
    gen = torch.Generator().manual_seed(0)
    explorer.begin(torch.ones(1, dtype=torch.bool), gen)
    for position, action, after in ((1, 0, 0), (0, 1, 0), (1, 1, 2)):
        explorer.observe(torch.tensor([position]), torch.tensor([action]), torch.tensor([0]), torch.tensor([after]))
    assert explorer.visits[0].tolist() == [2, 0, 1] and explorer.successor[1].tolist() == [0, 2]
    assert [int(explorer(torch.tensor([1]), gen)) for _ in range(5)] == [1] * 5
    # symbol 2 happens on the way into 2: the context becomes 2, where 0 is the less visited
    explorer.observe(torch.tensor([1]), torch.tensor([1]), torch.tensor([2]), torch.tensor([2]))
    explorer.observe(torch.tensor([2]), torch.tensor([0]), torch.tensor([0]), torch.tensor([2]))  # "none" keeps it
    assert explorer.context.tolist() == [2] and explorer.visits[2].tolist() == [0, 0, 2]
    assert int(explorer(torch.tensor([1]), gen)) == 0
    explorer.begin(torch.tensor([True]), gen)
    assert explorer.context.tolist() == [0]


def test_a_users_policy_drives_every_episode():
    def right(td):
        return td.set("action", torch.ones_like(td["cell"]))

    data = collect_dataset(Corridor(batch=2), num_episodes=3, policy=right, seed=1)
    assert bool((data.steps["action"] == 1).all()) and data.meta["behaviour"] == {"policy": "function"}
    assert int(data.episodes["explorer"].sum()) == 0
    with pytest.raises(ValueError, match="a behaviour .* or a policy, not both"):
        collect(Corridor(), 2, BehaviourConfig(), policy=right)
    with pytest.raises(TypeError, match="policy must be callable"):
        collect(Corridor(), 2, policy="right")


def test_what_an_env_without_an_explorer_is_told():
    with pytest.raises(ValueError, match="no explorer: the novelty explorer needs a discrete 'position'"):
        collect(Corridor(continuous_position=True), 2, BehaviourConfig(explorer_fraction=1.0))
    # uniform random data needs no explorer
    data = collect(Corridor(continuous_position=True), 2, BehaviourConfig(explorer_fraction=0.0))
    assert data.num_episodes == 2
    with pytest.raises(ValueError, match="batch_size and env options apply to a named env only"):
        collect_dataset(Corridor(), num_episodes=2, batch_size=8)
    with pytest.raises(TypeError, match="env must be an env name or a TorchRL EnvBase"):
        collect_dataset(3, num_episodes=2)
    with pytest.raises(ValueError, match="num_positions must be an int >= 1"):
        NoveltyExplorer(0, 2, 2)
    with pytest.raises(ValueError, match=r"positions must lie in \[0, 2\)"):
        NoveltyExplorer(2, 2, 2)(torch.tensor([2]), torch.Generator())


def test_the_explorer_can_be_chosen_on_a_built_in_domain():
    novelty = collect_dataset("dungeon_quest", num_episodes=8, batch_size=8, explorer="novelty", seed=0)
    subgoal = collect_dataset("dungeon_quest", num_episodes=8, batch_size=8, seed=0)  # auto: the subgoal explorer
    assert not torch.equal(novelty.steps["position"][:50], subgoal.steps["position"][:50])
    with pytest.raises(ValueError, match=r"explorer must be one of \['auto', 'subgoal', 'novelty'\]"):
        collect_dataset("dungeon_quest", num_episodes=8, explorer="curious")
    with pytest.raises(TypeError, match="subgoal_explorer needs a GridEnv or ContinuousEnv"):
        collect(Corridor(), 2, explorer="subgoal")
