"""Collect an :class:`~torchrl_automaton.data.OfflineDataset` from a batched env.

The env runs at its batch size with partial resets (``step_and_maybe_reset``); each row plays
episode after episode, and the flat stream of transitions is cut into episodes by ``done``.
Episode ids are handed out as rows become free, and no new episode starts once
``num_episodes`` have started; the run ends when all of them have finished. So the dataset
holds exactly ``num_episodes`` complete episodes, none selected by its length or outcome
(stopping at the ``num_episodes``-th *finished* episode would favour short ones).

Command line (prints the summary and writes the dataset folder)::

    python -m torchrl_automaton.data.collect dungeon_quest --episodes 10000 --out runs/dq/dataset
"""

from __future__ import annotations

import argparse
import math
import os
import sys
import time
from collections.abc import Callable

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase

from torchrl_automaton.automata import EpisodeEnd
from torchrl_automaton.data.dataset import OfflineDataset, env_signature
from torchrl_automaton.data.novelty import NoveltyExplorer
from torchrl_automaton.data.policies import BehaviourConfig, UniformPolicy, subgoal_explorer

__all__ = ["DEFAULT_NUM_EPISODES", "EXPLORERS", "collect", "collect_dataset"]

#: default dataset size: RPNI recovers the true Dungeon Quest DFA from it for 99 of 100
#: seeds (see docs/surrogate.md), and collecting it takes well under a second on 2 cores
DEFAULT_NUM_EPISODES = 2000


def _explorer_count(fraction: float, num_episodes: int) -> int:
    return math.floor(fraction * num_episodes + 0.5)


EXPLORERS = ("auto", "subgoal", "novelty")


def _explorer(env: EnvBase, kind: str, epsilon: float, signature: dict):
    """``auto``: the built-in domains' subgoal explorer, and for any other env with a discrete
    ``position`` and discrete actions the count-based :class:`NoveltyExplorer`."""
    from torchrl_automaton.envs.continuous import ContinuousEnv
    from torchrl_automaton.envs.grid import GridEnv

    built_in = isinstance(getattr(env, "base_env", env), (GridEnv, ContinuousEnv))
    if kind == "subgoal" or (kind == "auto" and built_in):
        return subgoal_explorer(env, epsilon)
    positions, action = signature["position"]["n"], signature["action"]
    if positions is None or action["kind"] != "discrete":
        raise ValueError(f"{type(env).__name__} has no explorer: the novelty explorer needs a discrete 'position' "
                         f"(a Categorical spec) and discrete actions, got position {signature['position']} and "
                         f"action {action}; collect with BehaviourConfig(explorer_fraction=0.0) (uniform random) or "
                         "give a policy")
    return NoveltyExplorer(positions, len(signature["alphabet"]), action["n"], epsilon)


def collect(
    env: EnvBase,
    num_episodes: int,
    behaviour: BehaviourConfig | None = None,
    *,
    policy: Callable[[TensorDictBase], TensorDictBase] | None = None,
    explorer: str = "auto",
    seed: int = 0,
    observation: bool = False,
    env_name: str | None = None,
    role: str | None = None,
    verbose: bool = False,
) -> OfflineDataset:
    """Run ``env`` (batched, 1-d batch) until ``num_episodes`` complete episodes are recorded.

    Args:
        env: a batched env writing ``position``, ``label``, ``success`` and the done flags
            (every env of :mod:`torchrl_automaton.envs`, possibly transformed, or a user's env
            with these keys). Its episodes must end (time limit).
        num_episodes: episodes to record (≥ 1).
        behaviour: the mix of explorer and uniform random episodes (default
            :class:`BehaviourConfig`). The explorer is the built-in domains' subgoal explorer,
            or for any other env the count-based :class:`~torchrl_automaton.data.NoveltyExplorer`
            (it needs a discrete ``position`` and discrete actions).
        policy: instead of ``behaviour``, a policy that drives every episode: called on the
            env's TensorDict, it writes ``"action"`` (a TorchRL policy module, for instance).
            Its own randomness is its own; ``seed`` still seeds the env.
        explorer: ``"auto"`` (above), ``"subgoal"`` or ``"novelty"`` (to compare them on a
            built-in domain).
        seed: seeds the behaviour policy and the env (``env.set_seed``); the same seed, env and
            batch size give the identical dataset.
        observation: also store ``observation`` and ``("next", "observation")``.
        env_name, role: recorded in the metadata (default: parsed from ``env.name``,
            ``"<name>/<role>"``).
        verbose: print the summary when done.

    Example:
        >>> from torchrl_automaton.data import BehaviourConfig, collect
        >>> from torchrl_automaton.envs import make_env
        >>> env = make_env("officeworld", "teacher", batch_size=[16])
        >>> data = collect(env, 40, BehaviourConfig(explorer_fraction=1.0), seed=3)
        >>> data.num_episodes, data.meta["env"], data.meta["role"], int(data.episodes["explorer"].sum())
        (40, 'officeworld', 'teacher', 40)
    """
    if isinstance(num_episodes, bool) or not isinstance(num_episodes, int):
        raise TypeError(f"num_episodes must be an int, got {type(num_episodes).__name__}")
    if num_episodes < 1:
        raise ValueError(f"num_episodes must be >= 1, got {num_episodes}")
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise TypeError(f"seed must be an int, got {type(seed).__name__}")
    if explorer not in EXPLORERS:
        raise ValueError(f"explorer must be one of {list(EXPLORERS)}, got {explorer!r}")
    if policy is not None and behaviour is not None:
        raise ValueError("give a behaviour (explorer/uniform mix) or a policy, not both: the policy drives every "
                         "episode")
    if policy is not None and not callable(policy):
        raise TypeError(f"policy must be callable on a TensorDict, got {type(policy).__name__}")
    behaviour = BehaviourConfig(explorer_fraction=0.0) if policy is not None else behaviour
    behaviour = BehaviourConfig() if behaviour is None else behaviour
    if not isinstance(behaviour, BehaviourConfig):
        raise TypeError(f"behaviour must be a BehaviourConfig, got {type(behaviour).__name__}")
    if len(env.batch_size) != 1:
        raise ValueError(f"collect needs an env with a 1-d batch size, got {tuple(env.batch_size)}")
    signature = env_signature(env)
    if env_name is None:
        env_name, _, parsed_role = str(getattr(env, "name", type(env).__name__)).partition("/")
        role = role if role is not None else (parsed_role or None)
    device = env.device
    rows = int(env.batch_size[0])
    gen = torch.Generator().manual_seed(seed)
    env.set_seed(seed)
    uniform = UniformPolicy(env.action_spec)
    discrete = signature["action"]["kind"] == "discrete"
    n_explorer = _explorer_count(behaviour.explorer_fraction, num_episodes)
    is_explorer = torch.zeros(num_episodes, dtype=torch.bool)
    is_explorer[torch.randperm(num_episodes, generator=gen)[:n_explorer]] = True
    guide = _explorer(env, explorer, behaviour.epsilon, signature) if n_explorer else None
    limit = signature["time_limit"]

    episode = torch.arange(rows)
    episode[episode >= num_episodes] = -1
    started = min(rows, num_episodes)
    row_explorer = is_explorer[episode.clamp_min(0)] & (episode >= 0)
    if guide is not None:
        guide.begin(torch.ones(rows, dtype=torch.bool), gen)
    ends = torch.full((num_episodes,), -1, dtype=torch.long)
    age = torch.zeros(rows, dtype=torch.long)
    record: dict[str, list[torch.Tensor]] = {k: [] for k in ("episode", "position", "action", "label", "next_position")}
    if observation:
        record |= {"observation": [], "next_observation": []}

    td = env.reset()
    while bool((episode >= 0).any()):
        position = td.get("position")
        pos_cpu = position.cpu()
        action = policy(td).get("action").cpu() if policy is not None else uniform(rows, gen)
        if guide is not None and bool(row_explorer.any()):
            guided = guide(pos_cpu, gen)
            if uniform.kind == "onehot":
                guided = torch.nn.functional.one_hot(guided, uniform.n).to(action.dtype)
            mask = row_explorer.view(-1, *([1] * (action.ndim - 1)))
            action = torch.where(mask, guided.to(action.dtype), action)
        td.set("action", action.to(device))
        td, td_next = env.step_and_maybe_reset(td)
        nxt = td.get("next")
        label, next_position = nxt.get("label").cpu(), nxt.get("position").cpu()
        index = uniform.index(action)
        if isinstance(guide, NoveltyExplorer):
            guide.observe(pos_cpu, index, label.reshape(rows), next_position)
        record["episode"].append(episode.clone())
        record["position"].append(pos_cpu)
        record["action"].append(index.long() if discrete else action)
        record["label"].append(label)
        record["next_position"].append(next_position)
        if observation:
            record["observation"].append(td.get("observation").cpu())
            record["next_observation"].append(nxt.get("observation").cpu())
        done = nxt.get("done").reshape(rows, -1).any(-1).cpu()
        age += 1
        if limit is None and bool((age > 100_000).any()):
            raise ValueError("an episode ran for 100,000 steps without ending; collect needs episodes that end")
        if bool(done.any()):
            success = nxt.get("success", None)
            if success is None:
                raise ValueError("the env's step output has no 'success' entry; collect needs it to tell "
                                 "successes from failures")
            success = success.reshape(rows, -1).any(-1).cpu()
            terminated = nxt.get("terminated").reshape(rows, -1).any(-1).cpu()
            end = torch.where(success, int(EpisodeEnd.SUCCESS),
                              torch.where(terminated, int(EpisodeEnd.FAILURE), int(EpisodeEnd.TIMEOUT)))
            finished = done & (episode >= 0)
            ends[episode[finished]] = end[finished]
            # new ids in row order for the rows that just finished, while ids remain
            new_ids = started + torch.cumsum(done.long(), 0) - 1
            new_ids = torch.where(new_ids < num_episodes, new_ids, -1)
            episode = torch.where(done, new_ids, episode)
            started = min(num_episodes, started + int(done.sum()))
            row_explorer = torch.where(done, is_explorer[episode.clamp_min(0)] & (episode >= 0), row_explorer)
            age = torch.where(done, 0, age)
            if guide is not None:
                guide.begin(done, gen)
        td = td_next

    ids = torch.stack(record["episode"]).reshape(-1)
    valid = ids >= 0
    # time-major stream: a stable sort by episode keeps each episode's steps in time order
    order = torch.sort(ids[valid], stable=True).indices
    take = lambda name: torch.cat(record[name])[valid][order]  # noqa: E731
    lengths = torch.bincount(ids[valid], minlength=num_episodes)
    steps = {
        "position": take("position"),
        "action": take("action"),
        "label": take("label"),
        "next": {"position": take("next_position")},
    }
    if observation:
        steps["observation"] = take("observation")
        steps["next"]["observation"] = take("next_observation")
    num_steps = int(lengths.sum())
    meta = signature | {
        "env": env_name,
        "role": role,
        "seed": seed,
        "batch_size": rows,
        "behaviour": {"policy": type(policy).__name__} if policy is not None else behaviour.to_dict(),
    }
    dataset = OfflineDataset(
        TensorDict(steps, batch_size=[num_steps]),
        TensorDict({"start": torch.cumsum(lengths, 0) - lengths, "length": lengths, "end": ends,
                    "explorer": is_explorer}, batch_size=[num_episodes]),
        meta,
    )
    if verbose:
        print(f"{env_name} ({role}): {dataset.summary()}".replace("\n", "\n  "))
    return dataset


def collect_dataset(
    env: str | EnvBase,
    role: str = "student",
    num_episodes: int = DEFAULT_NUM_EPISODES,
    *,
    batch_size: int | None = None,
    behaviour: BehaviourConfig | None = None,
    policy: Callable[[TensorDictBase], TensorDictBase] | None = None,
    explorer: str = "auto",
    seed: int = 0,
    observation: bool = False,
    path: str | os.PathLike | None = None,
    verbose: bool = False,
    **env_kwargs,
) -> OfflineDataset:
    """:func:`collect` from ``env``, and optionally save to ``path``.

    ``env`` is a registered name, built as ``make_env(env, role)`` at ``min(batch_size,
    num_episodes)`` rows (``batch_size`` default 1024, ``env_kwargs`` passed on), or a batched
    env of your own (then its batch size is used, and ``batch_size`` and ``env_kwargs`` are
    refused; ``role`` is recorded in the metadata). ``behaviour``, ``policy`` and ``explorer``
    choose the actions, as in :func:`collect`.

    Example:
        >>> from torchrl_automaton.data import collect_dataset
        >>> data = collect_dataset("blind_craftsman", "teacher", num_episodes=32, batch_size=32)
        >>> data.meta["env"], data.meta["role"], data.meta["time_limit"]
        ('blind_craftsman', 'teacher', 100)
        >>> from torchrl_automaton.envs import make_env
        >>> mine = make_env("dungeon_quest", batch_size=[8])
        >>> def along_the_row(td):  # any callable that writes "action"
        ...     return td.set("action", td["position"] % 4)
        >>> collect_dataset(mine, num_episodes=8, policy=along_the_row).meta["behaviour"]
        {'policy': 'function'}
    """
    if isinstance(num_episodes, bool) or not isinstance(num_episodes, int):
        raise TypeError(f"num_episodes must be an int, got {type(num_episodes).__name__}")
    if isinstance(env, EnvBase):
        if batch_size is not None or env_kwargs:
            raise ValueError("collect_dataset got an env: batch_size and env options apply to a named env only (the "
                             f"env's own batch size is {tuple(env.batch_size)})")
        env_name = None
    elif isinstance(env, str):
        from torchrl_automaton.envs import make_env

        batch_size = 1024 if batch_size is None else batch_size
        if isinstance(batch_size, bool) or not isinstance(batch_size, int) or batch_size < 1:
            raise ValueError(f"batch_size must be a positive int, got {batch_size!r}")
        env_name = env
        env = make_env(env_name, role=role, batch_size=[max(1, min(batch_size, num_episodes))], seed=seed,
                       **env_kwargs)
    else:
        raise TypeError(f"env must be an env name or a TorchRL EnvBase, got {type(env).__name__}")
    dataset = collect(env, num_episodes, behaviour, policy=policy, explorer=explorer, seed=seed,
                      observation=observation, env_name=env_name, role=role, verbose=verbose)
    if env_kwargs:
        dataset.meta["env_kwargs"] = dict(env_kwargs)
    if path is not None:
        dataset.save(path)
    return dataset


def main(argv: list[str] | None = None) -> int:
    """Command line: collect, print the summary, save."""
    torch.set_num_threads(1)
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("env")
    parser.add_argument("--role", default="student", choices=("student", "teacher"))
    parser.add_argument("--episodes", type=int, default=DEFAULT_NUM_EPISODES)
    parser.add_argument("--batch-size", type=int, default=1024)
    parser.add_argument("--explorer-fraction", type=float, default=BehaviourConfig.explorer_fraction)
    parser.add_argument("--epsilon", type=float, default=BehaviourConfig.epsilon)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--observation", action="store_true", help="also store observations")
    parser.add_argument("--out", required=True, help="dataset folder to write")
    args = parser.parse_args(argv)
    start = time.perf_counter()
    dataset = collect_dataset(args.env, args.role, args.episodes, batch_size=args.batch_size,
                              behaviour=BehaviourConfig(args.explorer_fraction, args.epsilon), seed=args.seed,
                              observation=args.observation, path=args.out, verbose=True)
    print(f"wrote {dataset.num_episodes:,} episodes to {args.out} in {time.perf_counter() - start:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
