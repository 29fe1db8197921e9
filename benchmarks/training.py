"""Training throughput of the shared loop: env frames/s and gradient steps/s per algorithm.

    python benchmarks/training.py [--frames 8192] [--steps 500]

For ``qlearning`` (5×5 Dungeon Quest teacher ⊗ DFA, online: batch 1, no replay), ``dqn``
(10×10 Dungeon Quest ⊗ DFA, batch 128) and ``td3`` (continuous Dungeon Quest ⊗ DFA, batch
128) it reports, with one torch thread:

* collection: frames/s of the ``Collector`` with the exploration policy, no training;
* gradient steps/s: ``loss → backward → optimizer step(s) → target update`` on replay samples
  (for ``qlearning``, on batch-1 chunks of a collected batch as the loop does);
* end to end: ``train`` over ``--frames`` frames (final evaluation included) with the
  configuration's update ratio, as frames/s and gradient steps/s.
"""

from __future__ import annotations

import argparse
import time

import torch
from torchrl.collectors import Collector

from torchrl_automaton.envs import make_env
from torchrl_automaton.trainers import TrainConfig, build_agent, make_agent_env, train

CONFIGS = {
    "qlearning": ("dungeon_quest", "teacher", TrainConfig(
        algo="qlearning", target_update="none", replay=False, batch_size=1, lr=0.5, gamma=0.99,
        frames_per_batch=64, num_envs=16, eval_episodes=16)),
    "dqn": ("dungeon_quest", "student", TrainConfig(
        algo="dqn", batch_size=128, utd=2, lr=1e-3, frames_per_batch=64, num_envs=16, eval_episodes=16)),
    "td3": ("dungeon_quest_continuous", "student", TrainConfig(
        algo="td3", target_update="soft", batch_size=128, utd=2, lr=1e-3, frames_per_batch=64, num_envs=16,
        eval_episodes=16)),
}


def env_fn(name: str, role: str, cfg: TrainConfig):
    def make(batch_size: int, seed: int):
        base = make_env(name, role=role, batch_size=[batch_size], seed=seed)
        return make_agent_env(base, cfg, base.task_dfa(), step_cost=0.01)

    return make


def bench(algo: str, frames: int, steps: int) -> dict[str, float]:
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
    chunk = 1 if algo == "qlearning" else cfg.batch_size
    start = time.perf_counter()
    for i in range(steps):
        index = torch.randint(data.shape[0], (chunk,))
        agent.update(data[index], i)
    grad_sps = steps / (time.perf_counter() - start)
    cfg = TrainConfig(**{**cfg.__dict__, "total_frames": frames})
    result = train(make, cfg)
    return {"collect_fps": collect_fps, "grad_sps": grad_sps, "train_fps": result.frames / result.seconds,
            "train_grad_sps": result.grad_steps / result.seconds, "utd": result.grad_steps / result.frames}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=8192)
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--algos", nargs="+", default=list(CONFIGS))
    args = parser.parse_args()
    torch.set_num_threads(1)
    print("| algo | env | batch | collection frames/s | gradient steps/s | train: frames/s | "
          "train: grad steps/s | grad steps per frame |")
    print("|---|---|---|---:|---:|---:|---:|---:|")
    for algo in args.algos:
        r = bench(algo, args.frames, args.steps)
        name, role, cfg = CONFIGS[algo]
        batch = 1 if algo == "qlearning" else cfg.batch_size
        print(f"| {algo} | {name} ({role}) | {batch} | {r['collect_fps']:,.0f} | {r['grad_sps']:,.0f} | "
              f"{r['train_fps']:,.0f} | {r['train_grad_sps']:,.0f} | {r['utd']:.3g} |", flush=True)


if __name__ == "__main__":
    main()
