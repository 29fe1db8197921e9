"""The offline dataset as replay: its steps as the transitions the agent's own env would have stored.

RLPD (Ball et al. 2023, "Efficient Online Reinforcement Learning with Offline Data") samples each
update's batch half from the offline data and half from the agent's own replay ("symmetric
sampling"); :func:`~torchrl_automaton.trainers.train` does that with ``cfg.offline_ratio`` of every
batch drawn from :func:`offline_transitions`. A student that starts from a teacher planned on the
same data keeps seeing the evidence its start was computed from, so a few thousand ε-greedy
frames of its own do not make up its whole replay.

The relabelling is the env's own: the observation of each stored position through the env's
observation table, the action in the env's action format, the episode's end (``done`` at its last
step, ``terminated`` unless the time limit cut it), and then the env's
:class:`~torchrl_automaton.transforms.AutomatonTransform` and the reward transforms after it
(:func:`~torchrl_automaton.trainers.baselines.reward_transforms_after`) run on the trajectories
as they would on a collected batch. After an automaton-terminal step the relabelling restarts ω at
the initial state and goes on with the episode's remaining steps: product transitions from
``(s, ω₀)`` that are as real as any (the product's dynamics are the same from every ``(s, ω)``).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import OneHot
from torchrl.envs import EnvBase, TransformedEnv

from torchrl_automaton.automata import EpisodeEnd
from torchrl_automaton.data import OfflineDataset
from torchrl_automaton.trainers.baselines import find_automaton_transform, reward_transforms_after

__all__ = ["OFFLINE_FLAG", "check_offline_transitions", "offline_transitions"]

#: the bool entry that marks a replay batch's rows drawn from the offline data (the default
#: demonstration key of :class:`~torchrl_automaton.objectives.LargeMarginDQNLoss`)
OFFLINE_FLAG = "offline"


def _observe(env: EnvBase):
    base = env
    while isinstance(base, TransformedEnv):
        base = base.base_env
    dynamics = getattr(base, "dynamics", None)
    return getattr(dynamics, "observe", None)


@torch.no_grad()
def offline_transitions(dataset: OfflineDataset, env: EnvBase, episodes: str = "all") -> TensorDictBase:
    """Every step of ``dataset`` as a flat ``[num_steps]`` TensorDict of ``env``'s transitions
    (``episodes="successful"``: of its episodes that reached the goal only, DQfD's demonstrations).

    ``env`` is the agent's env (env ⊗ DFA with its product reward, as
    :func:`~torchrl_automaton.trainers.make_agent_env` builds it), whose base env observes
    positions (``env.dynamics.observe``: the built-in domains). Each transition holds what a
    collected one holds for the losses: ``observation``, ``automaton_state`` (and the one-hot),
    ``action``, and in ``"next"`` the same plus ``label``, ``reward`` (the product reward),
    ``env_reward``, ``done``, ``terminated`` and ``truncated``.

    Example:
        >>> from torchrl_automaton.data import collect_dataset
        >>> from torchrl_automaton.envs import make_env
        >>> from torchrl_automaton.trainers import DQNConfig, make_agent_env
        >>> data = collect_dataset("dungeon_quest", "student", num_episodes=8, batch_size=8, seed=0)
        >>> base = make_env("dungeon_quest", batch_size=[4])
        >>> env = make_agent_env(base, DQNConfig(), base.task_dfa())
        >>> replay = offline_transitions(data, env)
        >>> replay.batch_size == (data.num_steps,), int(replay["next", "done"].sum()) == data.num_episodes
        (True, True)
    """
    if not isinstance(dataset, OfflineDataset):
        raise TypeError(f"dataset must be an OfflineDataset, got {type(dataset).__name__}")
    if not isinstance(env, EnvBase):
        raise TypeError(f"env must be the agent's EnvBase, got {type(env).__name__}")
    automaton = find_automaton_transform(env)
    rewards = [] if automaton is None else reward_transforms_after(env, automaton)
    if not rewards:
        raise ValueError("offline transitions are relabelled by the env's AutomatonTransform and ProductReward; "
                         "this env has no product reward (an automaton baseline's env has: make_agent_env)")
    observe = _observe(env)
    if observe is None:
        raise ValueError("offline transitions observe the dataset's positions through the env's observation table "
                         "(env.dynamics.observe: the built-in domains); this env has none")
    if episodes not in ("all", "successful"):
        raise ValueError(f"episodes must be 'all' or 'successful', got {episodes!r}")
    dataset.check_env(env)
    steps, chosen = dataset.steps, dataset.episodes
    if episodes == "successful":
        chosen = chosen[chosen["end"].long() == int(EpisodeEnd.SUCCESS)]
        if not chosen.shape[0]:  # (a TensorDict's numel() is 1 at batch [0])
            raise ValueError(f"episodes='successful': none of the dataset's {dataset.num_episodes} episodes reached "
                             "the goal")
    lengths, starts = chosen["length"].long(), chosen["start"].long()
    horizon = int(lengths.max())
    # [E, T] trajectories, padded past each episode's end with its last step (dropped below).
    offsets = torch.arange(horizon)
    valid = offsets < lengths[:, None]
    index = starts[:, None] + torch.minimum(offsets, lengths[:, None] - 1)
    last = offsets == (lengths[:, None] - 1)
    ended = (chosen["end"].long() != int(EpisodeEnd.TIMEOUT))[:, None] & last
    success = (chosen["end"].long() == int(EpisodeEnd.SUCCESS))[:, None] & last

    action = steps["action"]
    spec = env.full_action_spec[env.action_key]
    if isinstance(spec, OneHot):
        action = torch.nn.functional.one_hot(action.long(), spec.shape[-1]).to(spec.dtype)
    else:
        action = action.to(spec.dtype)
    shape = (*index.shape,)
    flag = lambda x: x.reshape(*shape, 1)  # noqa: E731
    reward_spec = env.full_reward_spec[env.reward_key]
    trajectory = TensorDict({
        "observation": observe(steps["position"][index]),
        env.action_key: action[index],
        "next": {
            "observation": observe(steps["next", "position"][index]),
            "label": steps["label"][index],
            env.reward_key: flag(success).to(reward_spec.dtype),
            "done": flag(last), "terminated": flag(ended), "truncated": flag(last & ~ended),
        },
    }, batch_size=shape)
    automaton(trajectory)
    for transform in rewards:
        trajectory = transform(trajectory)
    return trajectory[valid]


def check_offline_transitions(offline: TensorDictBase, env: EnvBase) -> tuple:
    """The keys ``offline`` shares with ``env``'s collected transitions, after checking that each
    has their shape and dtype; ``ValueError`` naming the first that does not."""
    if not isinstance(offline, TensorDictBase) or offline.batch_dims != 1 or not offline.shape[0]:
        raise ValueError(f"offline_data must be a non-empty flat TensorDict [N] of transitions, got "
                         f"{getattr(offline, 'batch_size', type(offline).__name__)}")
    fake = env.fake_tensordict()
    collected = set(fake.keys(include_nested=True, leaves_only=True))
    rows = env.batch_dims
    keys = []
    for key in offline.keys(include_nested=True, leaves_only=True):
        if key not in collected:
            continue
        mine, theirs = offline.get(key), fake.get(key)
        if mine.shape[1:] != theirs.shape[rows:] or mine.dtype != theirs.dtype:
            raise ValueError(f"offline_data[{key!r}] is {mine.dtype} {list(mine.shape[1:])} per transition; the env "
                             f"collects {theirs.dtype} {list(theirs.shape[rows:])}")
        keys.append(key)
    needed = [env.action_key, ("next", env.reward_key), ("next", "done"), ("next", "terminated")]
    missing = [k for k in needed if k not in keys]
    if missing:
        raise ValueError(f"offline_data lacks {missing}, which every update reads")
    return tuple(keys)
