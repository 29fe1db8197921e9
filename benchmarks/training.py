"""Training throughput of the shared loop: env frames/s and gradient steps/s per algorithm.

    python benchmarks/training.py [--frames 8192] [--steps 500] [--repeats 3]

The anchor is a **plain vectorized tabular Q-learning loop** on the same batched env ⊗ DFA
(16 envs, ``step_and_maybe_reset``, ε-greedy from the table, one ``index_put_`` of the 16
transitions per env step, no collector, buffer or TorchRL loss): the speed of the env itself
with the least training work around it. Each tabular row is compared with the anchor on its own
env, measured in the same run, as ``plain / train`` (1.0 = as fast as the plain loop).

Rows, with one torch thread:

* ``qlearning``: tabular Q-learning on the 5×5 Dungeon Quest teacher map and on the 10×10
  student map, one table update per collected batch of 64 frames (``batch_size=64``, no
  replay), and ``qlearning (online)``: one update per frame (``batch_size=1``);
* ``dqn`` (10×10 Dungeon Quest ⊗ DFA, batch 128) and ``td3`` (continuous Dungeon Quest ⊗
  DFA, batch 128).

Columns:

* collection: frames/s of the ``Collector`` with the exploration policy, no training;
* gradient steps/s: ``Agent.update`` on samples of the collected data (for ``qlearning``, a
  table update on a chunk of ``batch_size`` rows, as the loop does);
* end to end: ``train`` over ``--frames`` frames (its two greedy evaluations included) with the
  configuration's update ratio, as frames/s and gradient steps/s; the teacher rows keep their
  experience in a buffer and the student rows do not, as the pipeline's stages train them.
  ``train`` and the anchor run ``--repeats`` times each, alternating, and each reports its
  fastest run: on a shared machine one run of a few seconds measures the load as much as the code.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import time

import torch
from torchrl.collectors import Collector

from torchrl_automaton.envs import make_env
from torchrl_automaton.trainers import (
    DQNConfig,
    QLearningConfig,
    TD3Config,
    TrainConfig,
    build_agent,
    find_automaton_transform,
    make_agent_env,
    train,
)

_TABULAR = {"algo": "qlearning", "target_update": "none", "replay": False, "lr": 0.5, "gamma": 0.99,
            "frames_per_batch": 64, "num_envs": 16, "eval_episodes": 16, "eps_frames": 5000}
CONFIGS = {
    "qlearning": ("dungeon_quest", "teacher", QLearningConfig(**_TABULAR, batch_size=64)),
    "qlearning-student": ("dungeon_quest", "student", QLearningConfig(**_TABULAR, batch_size=64)),
    "qlearning-online": ("dungeon_quest", "teacher", QLearningConfig(**_TABULAR, batch_size=1)),
    "dqn": ("dungeon_quest", "student", DQNConfig(
        batch_size=128, utd=2, lr=1e-3, frames_per_batch=64, num_envs=16, eval_episodes=16)),
    "td3": ("dungeon_quest_continuous", "student", TD3Config(
        target_update="soft", batch_size=128, utd=2, lr=1e-3, frames_per_batch=64, num_envs=16,
        eval_episodes=16)),
}


def env_fn(name: str, role: str, cfg: TrainConfig):
    def make(batch_size: int, seed: int):
        base = make_env(name, role=role, batch_size=[batch_size], seed=seed)
        return make_agent_env(base, cfg, base.task_dfa(), step_cost=0.01)

    return make


def plain_loop(name: str, role: str, cfg: TrainConfig, frames: int) -> float:
    """Frames/s of the anchor: plain vectorized tabular Q-learning on the same env ⊗ DFA."""
    env = env_fn(name, role, cfg)(cfg.num_envs, 0)
    transform = find_automaton_transform(env)
    n, alpha, gamma = cfg.num_envs, cfg.lr, cfg.gamma
    table = torch.zeros(env.num_cells, transform.num_states, int(env.action_spec_unbatched.space.n))
    generator = torch.Generator().manual_seed(0)
    td = env.reset()
    start = time.perf_counter()
    for step in range(frames // n):
        eps = max(cfg.eps_end, cfg.eps_init - (cfg.eps_init - cfg.eps_end) * step * n / cfg.eps_frames)
        s, w = td["position"], td["automaton_state"]
        greedy = table[s, w].argmax(-1)
        random = torch.randint(table.shape[-1], (n,), generator=generator)
        td["action"] = torch.where(torch.rand(n, generator=generator) < eps, random, greedy)
        out, td = env.step_and_maybe_reset(td)
        nxt = out["next"]
        a = out["action"]
        bootstrap = table[nxt["position"], nxt["automaton_state"]].max(-1).values
        target = nxt["reward"].squeeze(-1) + gamma * (~nxt["terminated"].squeeze(-1)) * bootstrap
        q = table[s, w, a]
        table.index_put_((s, w, a), q + alpha * (target - q))
    return frames // n * n / (time.perf_counter() - start)


def bench(algo: str, frames: int, steps: int, repeats: int) -> dict[str, float]:
    name, role, cfg = CONFIGS[algo]
    make = env_fn(name, role, cfg)
    torch.manual_seed(0)
    env = make(cfg.num_envs, 0)
    agent = build_agent(env, cfg)
    collector = Collector(env, agent.exploration_policy, frames_per_batch=cfg.frames_per_batch,
                          total_frames=frames, auto_register_policy_transforms=False)
    start, batches = time.perf_counter(), []
    for data in collector:
        batches.append(data.reshape(-1))
    collect_fps = frames / (time.perf_counter() - start)
    collector.shutdown()
    data = torch.cat(batches)
    chunk = cfg.batch_size
    start = time.perf_counter()
    for i in range(steps):
        index = torch.randint(data.shape[0], (chunk,))
        agent.update(data[index], i)
    grad_sps = steps / (time.perf_counter() - start)
    cfg = dataclasses.replace(cfg, total_frames=frames)
    best, plain = None, 0.0
    for _ in range(repeats):
        # As the pipeline runs them: a teacher keeps its experience (for AutomatonQ.from_experience), a student none.
        result = train(make, cfg, keep_experience=role == "teacher")
        if best is None or result.seconds < best.seconds:
            best = result
        # The anchor right after each, so that both see the same load on the shared machine.
        if cfg.algo == "qlearning":
            plain = max(plain, plain_loop(name, role, cfg, frames))
    return {"collect_fps": collect_fps, "grad_sps": grad_sps, "train_fps": best.frames / best.seconds,
            "train_grad_sps": best.grad_steps / best.seconds, "utd": best.grad_steps / best.frames,
            "plain_fps": plain if cfg.algo == "qlearning" else float("nan")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=8192)
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--algos", nargs="+", default=list(CONFIGS))
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    if args.repeats < 1:
        parser.error(f"--repeats must be >= 1, got {args.repeats}")
    torch.set_num_threads(1)
    print("| algo | env | batch | collection frames/s | gradient steps/s | train: frames/s | "
          "train: grad steps/s | grad steps per frame | plain loop frames/s (anchor) | plain / train |")
    print("|---|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for algo in args.algos:
        r = bench(algo, args.frames, args.steps, args.repeats)
        name, role, cfg = CONFIGS[algo]
        anchor = ("– | –" if math.isnan(r["plain_fps"])
                  else f"{r['plain_fps']:,.0f} | **{r['plain_fps'] / r['train_fps']:.2f}×**")
        print(f"| {algo} | {name} ({role}) | {cfg.batch_size} | {r['collect_fps']:,.0f} | {r['grad_sps']:,.0f} | "
              f"{r['train_fps']:,.0f} | {r['train_grad_sps']:,.0f} | {r['utd']:.3g} | {anchor} |", flush=True)


if __name__ == "__main__":
    main()
