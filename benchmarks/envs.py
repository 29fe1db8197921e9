"""Env throughput: env-steps/s with random actions, batched env vs. its gymnasium registration.

For every env it times, on one CPU thread:

* ``loop``: ``rand_action`` + ``step_and_maybe_reset`` (what a ``Collector`` does per step,
  without the policy and storage), at batch 1 and batch 1024;
* ``rollout``: ``env.rollout(T, break_when_any_done=False)`` at batch 1024, which also stacks
  the ``T`` steps into one TensorDict (what a user storing trajectories pays);
* ``gym``: torchrl's ``GymEnv`` over the gymnasium id (one env), the same ``loop``.

Usage::

    python benchmarks/envs.py                 # every env, student maps, markdown table
    python benchmarks/envs.py --envs officeworld --role teacher --steps 500
"""

from __future__ import annotations

import argparse
import platform
import time

import torch

torch.set_num_threads(1)

from collector_rate import loop_rate  # noqa: E402  (benchmarks/ is on sys.path)
from torchrl.envs import GymEnv  # noqa: E402

from torchrl_automaton.envs import ENV_NAMES, gym_id, make_env  # noqa: E402


def _rollout_rate(env, steps: int) -> float:
    env.rollout(10, break_when_any_done=False)
    start = time.perf_counter()
    env.rollout(steps, break_when_any_done=False)
    return steps * env.batch_size.numel() / (time.perf_counter() - start)


def measure(name: str, role: str, steps: int, single_steps: int, repeats: int) -> dict[str, float]:
    """Best-of-``repeats`` env-steps/s of each path for one env."""
    best = lambda f: max(f() for _ in range(repeats))  # noqa: E731  (best-of filters scheduler noise)
    big = make_env(name, role=role, batch_size=[1024], seed=0)
    one = make_env(name, role=role, batch_size=[1], seed=0)
    gym = GymEnv(gym_id(name, role))
    gym.set_seed(0)
    return {
        "batch1": best(lambda: loop_rate(one, single_steps)),
        "batch1024": best(lambda: loop_rate(big, steps)),
        "rollout1024": best(lambda: _rollout_rate(big, steps)),
        "gym": best(lambda: loop_rate(gym, single_steps)),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", nargs="*", default=list(ENV_NAMES), choices=ENV_NAMES)
    parser.add_argument("--role", default="student", choices=("student", "teacher"))
    parser.add_argument("--steps", type=int, default=300, help="batched steps per timing (batch 1024)")
    parser.add_argument("--single-steps", type=int, default=2000, help="steps per timing at batch 1 and gym")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()

    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread, {platform.processor() or platform.machine()}")
    print()
    print("| env | batch 1 (steps/s) | batch 1024 loop (steps/s) | batch 1024 rollout (steps/s) "
          "| gymnasium via GymEnv (steps/s) | batch 1024 / gym |")
    print("|---|---:|---:|---:|---:|---:|")
    for name in args.envs:
        r = measure(name, args.role, args.steps, args.single_steps, args.repeats)
        print(f"| {name} | {r['batch1']:,.0f} | {r['batch1024']:,.0f} | {r['rollout1024']:,.0f} "
              f"| {r['gym']:,.0f} | {r['batch1024'] / r['gym']:,.0f}× |", flush=True)


if __name__ == "__main__":
    main()
