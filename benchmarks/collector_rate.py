"""Env-steps per second as a collector sees them, shared by the benchmark scripts."""

from __future__ import annotations

import time


def loop_rate(env, steps: int, warmup: int = 20) -> float:
    """Steps/s of ``rand_action`` + ``step_and_maybe_reset`` (a collector's per-step work,
    minus the policy and the storage), counting every row of a batched env."""
    td = env.reset()
    for _ in range(warmup):
        td = env.rand_action(td)
        _, td = env.step_and_maybe_reset(td)
    start = time.perf_counter()
    for _ in range(steps):
        td = env.rand_action(td)
        _, td = env.step_and_maybe_reset(td)
    return steps * env.batch_size.numel() / (time.perf_counter() - start)
