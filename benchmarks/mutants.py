"""Hand-made mutation testing: does the default test suite fail when the code is wrong?

Each entry of :data:`MUTANTS` is a one-line change of the library's semantics (an off-by-one, a
flipped comparison, a dropped mask, a wrong key, a skipped restore step) and the test files that
should notice it. The script copies the checkout to a temporary directory (the files git tracks
plus the untracked ones it does not ignore), runs the named tests there once unmutated (they
must pass), then for each mutant writes the mutated file into the copy, runs
``python -m pytest <tests> -x -q -p no:cacheprovider -m 'not slow' --hypothesis-seed=0`` with a
per-mutant timeout (no hypothesis example database and no deadlines, so that runs are
reproducible and a mutant's result depends neither on the ones before it nor on the machine's
load), and puts the original file back. The checkout itself is never modified.

A mutant is *killed* when the tests fail (or time out), and *survives* when they pass: then
either a test is missing, or the mutant is *equivalent* (no input can tell it from the original;
such entries carry the argument in ``equivalent``). See ``docs/testing.md``.

    python benchmarks/mutants.py --list                 # validate and list the mutants
    python benchmarks/mutants.py --module automata/     # run those whose file path contains it
    python benchmarks/mutants.py --only rpni.            # ids starting with "rpni."
    python benchmarks/mutants.py --skip critic_prior.    # all but those
    python benchmarks/mutants.py                        # all of them

Not collected by pytest (``testpaths`` is ``tests`` and ``torchrl_automaton``).
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = "torchrl_automaton/"
HYPOTHESIS_SEED = 0


@dataclass(frozen=True)
class Mutant:
    """``old`` (which must occur exactly once in ``file``) replaced by ``new``."""

    id: str
    file: str  # relative to the repository root
    old: str
    new: str
    tests: tuple[str, ...]  # pytest paths or node ids, relative to the repository root
    equivalent: str = ""  # why no test can kill it, for a mutant expected to survive

    @property
    def module(self) -> str:
        return self.file[len(PACKAGE):] if self.file.startswith(PACKAGE) else self.file


def _m(id: str, file: str, old: str, new: str, *tests: str, equivalent: str = "") -> Mutant:
    return Mutant(id, file, old, new, tests, equivalent)


A = "torchrl_automaton/automata/"
T = "torchrl_automaton/transforms/"
O = "torchrl_automaton/objectives/"  # noqa: E741
TR = "torchrl_automaton/trainers/"
DFA_T, RPNI_T, TRACES_T = "tests/test_dfa.py", "tests/test_rpni.py", "tests/test_traces.py"
TRANSFORM_T, GYM_T = "tests/test_transforms.py", "tests/test_transforms_gym.py"
OBJ_T, CRITIC_T, QPRIOR_T = "tests/test_objectives.py", "tests/test_critic_prior.py", "tests/test_q_prior.py"
TRAIN_T = "tests/test_trainers.py"

MUTANTS: list[Mutant] = [
    # ------------------------------------------------------------------ automata/dfa.py
    _m("dfa.equivalent-reversed", A + "dfa.py",
       "                return word[::-1]",
       "                return word",
       DFA_T),
    _m("dfa.from_dict-bool-delta", A + "dfa.py",
       "not all(type(t) is int and 0 <= t < len(delta) for row in delta for t in row)",
       "not all(isinstance(t, int) and 0 <= t < len(delta) for row in delta for t in row)",
       DFA_T),
    _m("dfa.from_dict-bool-states", A + "dfa.py",
       "all(type(q) is int and 0 <= q < len(delta) for q in states)",
       "all(isinstance(q, int) and 0 <= q < len(delta) for q in states)",
       DFA_T),
    _m("dfa.canonical-dfs", A + "dfa.py",
       "            q = queue.popleft()\n            for target in rows[q]:",
       "            q = queue.pop()\n            for target in rows[q]:",
       DFA_T),
    _m("dfa.minimize-ignores-own-block", A + "dfa.py",
       "signature = (block[q], *(block[t] for t in row))",
       "signature = tuple(block[t] for t in row)",
       DFA_T),
    _m("dfa.minimize-last-representative", A + "dfa.py",
       "representative[block_t.flip(0)] = torch.arange(dfa.num_states - 1, -1, -1)",
       "representative[block_t] = torch.arange(dfa.num_states)",
       DFA_T,
       equivalent="every member of a Moore block has the same output and its successors in the same "
                  "blocks (the refinement stopped), so any representative gives the same quotient; "
                  "the final canonical() renumbering makes the tensors identical"),
    _m("dfa.distance-no-increment", A + "dfa.py",
       "dist[p] = dist[q] + 1",
       "dist[p] = dist[q]",
       DFA_T),
    _m("dfa.distance-overwrites-accepting", A + "dfa.py",
       "                if dist[p] < 0:",
       "                if dist[p] <= 0:",
       DFA_T),
    _m("dfa.symbols-off-by-one", A + "dfa.py",
       "if symbols.numel() and (symbols.min() < 0 or symbols.max() >= self.alphabet_size):",
       "if symbols.numel() and (symbols.min() < 0 or symbols.max() > self.alphabet_size):",
       DFA_T),
    _m("dfa.eq-ignores-dead", A + "dfa.py",
       "                and bool((self.dead == other.dead).all()))",
       ")",
       DFA_T, RPNI_T),
    _m("dfa.completion-to-initial", A + "dfa.py",
       "delta = torch.arange(num_states).unsqueeze(1).repeat(1, size)",
       "delta = torch.zeros(num_states, size, dtype=torch.long)",
       DFA_T),
    # ------------------------------------------------------------------ automata/rpni.py
    _m("rpni.no-canonical-renumbering", A + "rpni.py",
       "    return dfa.minimize()",
       "    return dfa",
       RPNI_T),
    _m("rpni.fold-ignores-conflicts", A + "rpni.py",
       "                elif out_q != out_n:",
       "                elif False:",
       RPNI_T),
    _m("rpni.undo-keeps-outputs", A + "rpni.py",
       "                    for node in changed_outputs:\n                        output[node] = UNKNOWN",
       "                    for node in changed_outputs:\n                        pass",
       RPNI_T),
    _m("rpni.undo-keeps-slots", A + "rpni.py",
       "                    for slot in changed_slots:\n                        child[slot] = -1",
       "                    for slot in changed_slots:\n                        pass",
       RPNI_T),
    _m("rpni.last-red-first", A + "rpni.py",
       "        for r in red:\n            child[blue_slot] = r",
       "        for r in reversed(red):\n            child[blue_slot] = r",
       RPNI_T),
    _m("rpni.missing-transition-to-initial", A + "rpni.py",
       "index[c] if c >= 0 else i for c in row",
       "index[c] if c >= 0 else 0 for c in row",
       RPNI_T),
    _m("rpni.false-label-is-dead", A + "rpni.py",
       "return None, int(Output.ACCEPT if label else Output.NEUTRAL)",
       "return None, int(Output.ACCEPT if label else Output.DEAD)",
       RPNI_T),
    _m("rpni.prefix-conflict-ignored", A + "rpni.py",
       "        elif known != value:",
       "        elif False:",
       RPNI_T, TRACES_T),
    _m("rpni.alphabet-off-by-one", A + "rpni.py",
       "alphabet_size = max(alphabet_size, 1 + max(seq))",
       "alphabet_size = max(alphabet_size, max(seq))",
       RPNI_T),
    _m("rpni.unlabelled-output", A + "rpni.py",
       "outputs[i] = max(output[node], int(Output.NEUTRAL))",
       "outputs[i] = output[node]",
       RPNI_T,
       equivalent="an unlabelled state keeps output -1, which is neither ACCEPT nor DEAD, so the "
                  "accepting and dead flags built from it are those of NEUTRAL"),
    # ------------------------------------------------------------------ automata/traces.py
    _m("traces.keeps-symbol-zero", A + "traces.py",
       "events = steps & (labels != 0)",
       "events = steps",
       TRACES_T),
    _m("traces.length-off-by-one", A + "traces.py",
       "steps = torch.arange(horizon).expand(num, horizon) < lengths.unsqueeze(1)",
       "steps = torch.arange(horizon).expand(num, horizon) <= lengths.unsqueeze(1)",
       TRACES_T),
    _m("traces.failure-is-neutral", A + "traces.py",
       "EpisodeEnd.FAILURE: Output.DEAD}",
       "EpisodeEnd.FAILURE: Output.NEUTRAL}",
       TRACES_T),
    _m("traces.collapse-keeps-repeats", A + "traces.py",
       "if not kept or kept[-1] != symbol:",
       "if True:",
       TRACES_T),
    _m("traces.collapse-conflict-ignored", A + "traces.py",
       "            elif merged[at] != out:",
       "            elif False:",
       TRACES_T),
    _m("traces.max-length-refused", A + "traces.py",
       "lengths.max() > horizon",
       "lengths.max() >= horizon",
       TRACES_T),
    # ------------------------------------------------------------------ transforms/automaton.py
    _m("automaton.partial-reset-all-rows", T + "automaton.py",
       "            omega = torch.where(_as_batch(reset, batch_shape), omega, previous)",
       "            omega = omega",
       TRANSFORM_T),
    _m("product_reward.partial-reset-env-reward", T + "product_reward.py",
       "value = torch.where(_like(_as_batch(reset, batch_shape), previous), value, previous)",
       "value = value",
       TRANSFORM_T),
    _m("automaton.skipped-row-steps", T + "automaton.py",
       "            omega_next = torch.where(stepped, omega_next, omega)",
       "            omega_next = omega_next",
       TRANSFORM_T),
    _m("automaton.skipped-row-terminates", T + "automaton.py",
       "                terminal = terminal & stepped",
       "                terminal = terminal",
       TRANSFORM_T),
    _m("product_reward.accept-dead-swapped", T + "product_reward.py",
       "reward = torch.where(dfa.accepting[entered], self.accept_reward,",
       "reward = torch.where(dfa.accepting[entered], self.dead_reward,",
       TRANSFORM_T),
    _m("product_reward.shaping-without-gamma", T + "product_reward.py",
       "shaped = self.shaping_scale * (self.gamma * phi.unsqueeze(0) - phi.unsqueeze(1))",
       "shaped = self.shaping_scale * (phi.unsqueeze(0) - phi.unsqueeze(1))",
       TRANSFORM_T),
    _m("product_reward.step-cost-sign", T + "product_reward.py",
       "otherwise = -self.step_cost + ",
       "otherwise = self.step_cost + ",
       TRANSFORM_T),
    _m("product_reward.before-and-after-swapped", T + "product_reward.py",
       "index = torch.add(omega_next, omega, alpha=self.num_states)",
       "index = torch.add(omega, omega_next, alpha=self.num_states)",
       TRANSFORM_T),
    _m("automaton.dead-does-not-terminate", T + "automaton.py",
       "terminal = (dfa.accepting | dfa.dead)[successor] & self.terminate",
       "terminal = dfa.accepting[successor] & self.terminate",
       TRANSFORM_T),
    _m("product_reward.potential-unreachable-zero", T + "product_reward.py",
       "torch.where(reachable, -dist.float() / max_dist + 0.0, torch.tensor(-1.0))",
       "torch.where(reachable, -dist.float() / max_dist + 0.0, torch.tensor(0.0))",
       TRANSFORM_T),
    _m("automaton.label-off-by-one", T + "automaton.py",
       "if low < 0 or high >= self.num_symbols:",
       "if low < 0 or high > self.num_symbols:",
       TRANSFORM_T),
    _m("automaton.onehot-sum-unchecked", T + "automaton.py",
       "if not bool(binary.all() & (label.sum(-1) == 1).all()):",
       "if not bool(binary.all()):",
       TRANSFORM_T),
    _m("automaton.offline-no-restart", T + "automaton.py",
       "omega = torch.where(ended, 0, self.next_state_table[flat])",
       "omega = self.next_state_table[flat]",
       TRANSFORM_T),
    _m("automaton.offline-ignores-automaton-end", T + "automaton.py",
       "ended = done[..., t] | self.terminal_table[flat] if self.terminate else done[..., t]",
       "ended = done[..., t]",
       TRANSFORM_T),
    _m("product_reward.stored-overwrites-env-reward", T + "product_reward.py",
       "        env_reward = next_tensordict.get(keys.env_reward, None)",
       "        env_reward = None",
       TRANSFORM_T, GYM_T),
    # ------------------------------------------------------------------ transforms/labeling.py
    _m("labeling.events-every-step", T + "labeling.py",
       "            symbols = torch.where(symbols != region, symbols, 0)\n        next_tensordict",
       "            symbols = symbols\n        next_tensordict",
       GYM_T),
    _m("labeling.region-never-updated", T + "labeling.py",
       "            next_tensordict.set(self.region_key, symbols)",
       "            next_tensordict.set(self.region_key, region)",
       GYM_T),
    _m("labeling.range-off-by-one", T + "labeling.py",
       "((symbols < 0) | (symbols >= len(self.alphabet)))",
       "((symbols < 0) | (symbols > len(self.alphabet)))",
       GYM_T),
    _m("labeling.offline-region-from-next", T + "labeling.py",
       "region = self._symbols(tensordict, \"trajectory's root\")",
       "region = self._symbols(nxt, \"trajectory's root\")",
       GYM_T, TRANSFORM_T),
    _m("labeling.reset-emits-region", T + "labeling.py",
       "tensordict_reset.set(self.out_key, torch.zeros(batch_shape, dtype=torch.long, device=tensordict_reset.device))",
       "tensordict_reset.set(self.out_key, self._symbols(tensordict_reset, \"reset output\"))",
       GYM_T),
    # ------------------------------------------------------------------ objectives/automaton_q.py
    _m("automaton_q.index-off-by-one", O + "automaton_q.py",
       "        if low < 0 or high >= size:",
       "        if low < 0 or high > size:",
       OBJ_T),
    _m("automaton_q.flat-index-wrong-stride", O + "automaton_q.py",
       "flat = (omega * self.alphabet_size + sigma).to(self._counts.device)",
       "flat = (omega * self.num_states + sigma).to(self._counts.device)",
       OBJ_T),
    _m("automaton_q.mask-dropped", O + "automaton_q.py",
       "            omega, sigma, values = omega[keep], sigma[keep], values[keep]",
       "            pass",
       OBJ_T),
    _m("automaton_q.chunk-drops-a-sample", O + "automaton_q.py",
       "chunk = flat[start : start + chunk_size]",
       "chunk = flat[start : start + chunk_size - 1]",
       OBJ_T),
    _m("automaton_q.greedy-value", O + "automaton_q.py",
       "            if \"action_value\" in keys:\n                value_key = \"action_value\"",
       "            if \"chosen_action_value\" in keys:\n                value_key = \"chosen_action_value\"",
       OBJ_T),
    _m("automaton_q.unseen-value-allowed", O + "automaton_q.py",
       "if bool(((counts == 0) & (q_avg != 0)).any()):",
       "if False:",
       OBJ_T),
    # ------------------------------------------------------------------ objectives/distillation.py
    _m("distillation.min-count-strict", O + "distillation.py",
       "seen = self.teacher_counts.view(-1)[flat] >= self.min_teacher_count",
       "seen = self.teacher_counts.view(-1)[flat] > self.min_teacher_count",
       OBJ_T),
    _m("distillation.eta-counted-in-eval", O + "distillation.py",
       "            if self.training:",
       "            if True:",
       OBJ_T),
    _m("distillation.eta-off-by-one", O + "distillation.py",
       "beta = torch.pow(self.rho, self.eta.view(-1)[flat])",
       "beta = torch.pow(self.rho, self.eta.view(-1)[flat] + 1)",
       OBJ_T),
    _m("distillation.eta-duplicates-once", O + "distillation.py",
       "self.eta.view(-1).index_add_(0, flat, torch.ones_like(flat))",
       "self.eta.view(-1)[flat] += 1",
       OBJ_T),
    _m("distillation.blend-no-one-minus-beta", O + "distillation.py",
       "return beta * teacher + (1 - beta) * target",
       "return beta * teacher + target",
       OBJ_T),
    _m("distillation.value-estimate-unblended", O + "distillation.py",
       "        return self.blend(tensordict, target)",
       "        return target",
       OBJ_T),
    _m("distillation.forward-stale-advantage", O + "distillation.py",
       "tensordict.set(keys.advantage, blended - value)",
       "tensordict.set(keys.advantage, target - value)",
       OBJ_T),
    _m("distillation.rewrap-drops-eta", O + "distillation.py",
       "        new.eta.copy_(self.eta)",
       "        pass",
       OBJ_T),
    _m("distillation.init-overwrites-unseen", O + "distillation.py",
       "    seen = counts.sum(-1) > 0",
       "    seen = counts.sum(-1) >= 0",
       OBJ_T),
    _m("distillation.init-unweighted-mean", O + "distillation.py",
       "per_state = (q_avg * counts).sum(-1) / counts.sum(-1).clamp_min(1)",
       "per_state = q_avg.mean(-1)",
       OBJ_T),
    _m("distillation.rho-one-refused", O + "distillation.py",
       "    if not 0.0 <= rho <= 1.0:",
       "    if not 0.0 <= rho < 1.0:",
       OBJ_T),
    # ------------------------------------------------------------------ objectives/critic_prior.py
    _m("critic_prior.targets-not-copied", O + "critic_prior.py",
       "    _copy_into(target, params)\n    return float(error.detach()) / len(parameter_sets)",
       "    return float(error.detach()) / len(parameter_sets)",
       CRITIC_T),
    _m("critic_prior.sampler-never-last", O + "critic_prior.py",
       ".clamp_max(per_cell[cell] - 1)",
       ".clamp_max(per_cell[cell] - 2)",
       CRITIC_T),
    _m("critic_prior.state-values-mean", O + "critic_prior.py",
       "    return table.detach().max(-1).values",
       "    return table.detach().mean(-1)",
       CRITIC_T),
    _m("critic_prior.actor-descends", O + "critic_prior.py",
       "        (-value).backward()",
       "        value.backward()",
       CRITIC_T),
    _m("critic_prior.actor-moves-critic-grad", O + "critic_prior.py",
       "critic_weights = parameter_sets[0].detach()",
       "critic_weights = parameter_sets[0]",
       CRITIC_T),
    _m("critic_prior.cell-bound-off-by-one", O + "critic_prior.py",
       "if low < 0 or (num_abstract_states is not None and high >= num_abstract_states):",
       "if low < 0 or (num_abstract_states is not None and high > num_abstract_states):",
       CRITIC_T),
    _m("critic_prior.q-prior-ignores-abstraction", O + "critic_prior.py",
       "    lifted = teacher_table[:, :, columns]  # [S, Q, A]",
       "    lifted = teacher_table",
       QPRIOR_T),
    # ------------------------------------------------------------------ trainers/checkpoint.py
    _m("checkpoint.skip-optimizer", TR + "checkpoint.py",
       "        opt.load_state_dict(opt_state)",
       "        pass",
       TRAIN_T),
    _m("checkpoint.skip-rng", TR + "checkpoint.py",
       "    torch.set_rng_state(state[\"torch_rng\"])",
       "    pass",
       TRAIN_T),
    _m("checkpoint.skip-loss", TR + "checkpoint.py",
       "    agent.loss.load_state_dict(state[\"loss\"])",
       "    pass",
       TRAIN_T),
    _m("checkpoint.skip-exploration", TR + "checkpoint.py",
       "    agent.exploration.load_state_dict(state[\"exploration\"])",
       "    pass",
       TRAIN_T),
    _m("checkpoint.skip-updater-counter", TR + "checkpoint.py",
       "        agent.target_updater.counter = state[\"updater_counter\"]",
       "        pass",
       TRAIN_T),
    _m("checkpoint.skip-buffer", TR + "checkpoint.py",
       "    buffer.load_state_dict(state[\"buffer\"])",
       "    pass",
       TRAIN_T),
    _m("checkpoint.config-unchecked", TR + "checkpoint.py",
       "    if changed:",
       "    if False:",
       TRAIN_T),
    _m("checkpoint.lr-free-field", TR + "checkpoint.py",
       "_FREE_FIELDS = (\"progress\",)",
       "_FREE_FIELDS = (\"progress\", \"lr\")",
       TRAIN_T),
    _m("checkpoint.version-unchecked", TR + "checkpoint.py",
       "    if state.get(\"version\") != _VERSION:",
       "    if False:",
       TRAIN_T),
    _m("checkpoint.format-unchecked", TR + "checkpoint.py",
       "if not isinstance(state, dict) or state.get(\"format\") != _FORMAT:",
       "if not isinstance(state, dict):",
       TRAIN_T),
    # ------------------------------------------------------------------ trainers/baselines.py
    _m("baselines.crm-copies-real-termination", TR + "baselines.py",
       "term = (automaton.terminal_table[flat] | env_term.repeat(Q))",
       "term = (real_term.repeat(Q) | env_term.repeat(Q))",
       TRAIN_T),
    _m("baselines.crm-env-term-includes-automaton", TR + "baselines.py",
       "env_term = terminated.reshape(B, -1).any(-1) & ~real_term",
       "env_term = terminated.reshape(B, -1).any(-1)",
       TRAIN_T),
    _m("baselines.crm-done-drops-truncation", TR + "baselines.py",
       "done = term if truncated is None else term | truncated.repeat(Q, *([1] * (truncated.ndim - 1)))",
       "done = term",
       TRAIN_T),
    _m("baselines.crm-omega-interleaved", TR + "baselines.py",
       "omega = torch.arange(Q).repeat_interleave(B)",
       "omega = torch.arange(Q).repeat(B)",
       TRAIN_T),
    _m("baselines.crm-next-onehot-of-omega", TR + "baselines.py",
       "out.set((\"next\", keys.automaton_onehot), automaton.onehot_table[nxt_omega])",
       "out.set((\"next\", keys.automaton_onehot), automaton.onehot_table[omega])",
       TRAIN_T),
    _m("baselines.crm-reward-of-real-pair", TR + "baselines.py",
       "            transform._step(out, out.get(\"next\"))",
       "            pass",
       TRAIN_T),
    _m("baselines.reward-kwargs-overridden", TR + "baselines.py",
       "ProductReward(dfa, **({\"gamma\": cfg.gamma} | reward_options))",
       "ProductReward(dfa, **(reward_options | {\"gamma\": cfg.gamma}))",
       TRAIN_T),
    _m("baselines.transform-kwargs-overridden", TR + "baselines.py",
       "AutomatonTransform(dfa, **({\"onehot\": True} | options))",
       "AutomatonTransform(dfa, **(options | {\"onehot\": True}))",
       TRAIN_T),
    # ------------------------------------------------------------------ the other rows
    _m("surrogate_env.label-shares-uniform", "torchrl_automaton/surrogate/env.py",
       "label = (self._label_cdf.index_select(0, flat * S + nxt) <= u[:, 1:]).sum(-1)",
       "label = (self._label_cdf.index_select(0, flat * S + nxt) <= u[:, :1]).sum(-1)",
       "tests/test_surrogate_env.py"),
    _m("report.ci-5-95", "experiments/report.py",
       "float(np.percentile(stats, 2.5)), float(np.percentile(stats, 97.5))",
       "float(np.percentile(stats, 5)), float(np.percentile(stats, 95))",
       "tests/test_report.py"),
    _m("report.bootstrap-not-stratified", "experiments/report.py",
       "    draws = np.concatenate([s[rng.integers(0, len(s), size=(RESAMPLES, len(s)))] for s in strata], axis=1)",
       "    draws = pooled[rng.integers(0, len(pooled), size=(RESAMPLES, len(pooled)))]",
       "tests/test_report.py"),
    _m("train.frames-to-90-strict", "torchrl_automaton/pipeline/artifacts.py",
       "first = next((f for f, s in zip(frames, success) if s >= threshold), None)",
       "first = next((f for f, s in zip(frames, success) if s > threshold), None)",
       # the rest of the file runs the whole pipeline in subprocesses (minutes)
       "tests/test_experiment_train.py::test_curve_figures_count_exactly_90_percent_as_reached"),
]


# ---------------------------------------------------------------------- running
def pytest_configure(config) -> None:
    """As a pytest plugin (``-p benchmarks.mutants``): no hypothesis deadlines. A mutant is killed
    by a wrong result, not by an example that ran slowly on a loaded machine."""
    from hypothesis import settings

    settings.register_profile("mutants", deadline=None)
    settings.load_profile("mutants")


def validate(mutants: list[Mutant], root: Path) -> None:
    """Every id unique, every ``old`` exactly once in its file, every mutated file compiles."""
    problems = []
    ids = [m.id for m in mutants]
    for dup in sorted({i for i in ids if ids.count(i) > 1}):
        problems.append(f"duplicate id {dup!r}")
    for m in mutants:
        path = root / m.file
        if not path.is_file():
            problems.append(f"{m.id}: {m.file} does not exist")
            continue
        text = path.read_text()
        count = text.count(m.old)
        if count != 1:
            problems.append(f"{m.id}: the original snippet occurs {count} times in {m.file} (must be exactly once): "
                            f"{m.old!r}")
            continue
        if m.old == m.new:
            problems.append(f"{m.id}: the mutation changes nothing")
            continue
        try:
            compile(text.replace(m.old, m.new), m.file, "exec")
        except SyntaxError as err:
            problems.append(f"{m.id}: the mutated {m.file} does not compile: {err}")
        for test in m.tests:
            if not (root / test.split("::")[0]).exists():
                problems.append(f"{m.id}: test path {test} does not exist")
    if problems:
        raise SystemExit("invalid mutants:\n  " + "\n  ".join(problems))


def copy_checkout(root: Path, dest: Path) -> None:
    """The files git tracks plus the untracked ones it does not ignore (everything if no git)."""
    try:
        listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"], cwd=root,
                                capture_output=True, check=True).stdout.decode().split("\0")
    except (OSError, subprocess.CalledProcessError):
        shutil.copytree(root, dest, dirs_exist_ok=True,
                        ignore=shutil.ignore_patterns(".git", "__pycache__", "*.egg-info", ".hypothesis",
                                                      "multirun", "outputs"))
        return
    for name in filter(None, listed):
        source = root / name
        if source.is_file():
            target = dest / name
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)


def _limit_memory(gigabytes: float):
    """A ``preexec_fn`` capping the test process's address space: a mutant that makes a loop grow a
    list forever fails with MemoryError instead of taking the machine's memory."""
    if not gigabytes:
        return None
    try:
        import resource
    except ImportError:  # not on Windows
        return None
    limit = int(gigabytes * 2**30)

    def apply() -> None:
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    return apply


def run_tests(workdir: Path, tests: tuple[str, ...], timeout: float,
              memory_gb: float = 0.0) -> tuple[str, float, str]:
    """``("passed" | "failed" | "timeout", seconds, first failure or error line)``."""
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join([str(workdir), *filter(None, [env.get("PYTHONPATH")])])
    # No bytecode: a mutant the size of the original written in the same second would otherwise
    # be shadowed by the original's cached .pyc (its check is mtime in seconds + size).
    env["PYTHONDONTWRITEBYTECODE"] = "1"
    # Reproducible property tests: one hypothesis seed, and no example database carrying a failure
    # found on one mutant over to the next.
    shutil.rmtree(workdir / ".hypothesis", ignore_errors=True)
    # "-p benchmarks.mutants": this module is also a pytest plugin, see pytest_configure below.
    command = [sys.executable, "-m", "pytest", *tests, "-x", "-q", "-rf", "-p", "no:cacheprovider", "-m", "not slow",
               f"--hypothesis-seed={HYPOTHESIS_SEED}", "-p", "benchmarks.mutants"]
    start = time.perf_counter()
    process = subprocess.Popen(command, cwd=workdir, env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                               text=True, start_new_session=True, preexec_fn=_limit_memory(memory_gb))
    try:
        output, _ = process.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(process.pid, signal.SIGKILL)  # the test run and whatever it spawned
        process.communicate()
        return "timeout", time.perf_counter() - start, f"no result within {timeout:.0f} s"
    seconds = time.perf_counter() - start
    if process.returncode == 0:
        return "passed", seconds, ""
    failed = [line for line in output.splitlines() if line.startswith(("FAILED", "ERROR"))]
    detail = failed[0] if failed else (output.strip().splitlines() or [f"exit status {process.returncode}"])[-1]
    return "failed", seconds, detail


def summarize(results: list[tuple[Mutant, str, float, str]]) -> str:
    lines = ["| mutant | module | result | s | killed by / note |", "|---|---|---|---:|---|"]
    for m, status, seconds, detail in results:
        result = {"failed": "killed", "timeout": "killed (timeout)", "passed": "SURVIVED"}[status]
        if status == "passed" and m.equivalent:
            result = "survived (equivalent)"
        note = m.equivalent if status == "passed" else re.sub(r"\s+", " ", detail)[:110]
        lines.append(f"| {m.id} | {m.module} | {result} | {seconds:.0f} | {note} |")
    by_module: dict[str, list[str]] = defaultdict(list)
    for m, status, _, _ in results:
        by_module[m.module].append(status)
    lines += ["", "| module | mutants | killed | survived | survival |", "|---|---:|---:|---:|---:|"]
    for module, statuses in sorted(by_module.items()):
        alive = statuses.count("passed")
        lines.append(f"| {module} | {len(statuses)} | {len(statuses) - alive} | {alive} | "
                     f"{100 * alive / len(statuses):.0f}% |")
    total = [s for _, s, _, _ in results]
    alive = total.count("passed")
    if total:
        lines.append(f"| **all** | {len(total)} | {len(total) - alive} | {alive} | {100 * alive / len(total):.0f}% |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--module", action="append", default=[],
                        help="run the mutants whose file path contains this (repeatable), e.g. automata/ or "
                             "trainers/checkpoint.py")
    parser.add_argument("--only", action="append", default=[], help="run the mutants whose id starts with this")
    parser.add_argument("--skip", action="append", default=[], help="leave out the mutants whose id starts with this")
    parser.add_argument("--list", action="store_true", help="validate and list the mutants, run nothing")
    parser.add_argument("--timeout", type=float, default=None,
                        help="seconds per mutant's test run (default: 5 × the unmutated run's time, at least "
                             "60 s; 600 s with --no-baseline)")
    parser.add_argument("--memory-gb", type=float, default=8.0,
                        help="address-space limit of each test process in GiB (0: none; default 8)")
    parser.add_argument("--no-baseline", action="store_true",
                        help="skip checking that the tests pass on the unmutated code")
    parser.add_argument("--out", type=Path, help="also write the tables (markdown) to this file")
    args = parser.parse_args(argv)

    validate(MUTANTS, ROOT)
    chosen = [m for m in MUTANTS
              if (not args.module or any(part in m.file for part in args.module))
              and (not args.only or any(m.id.startswith(prefix) for prefix in args.only))
              and not any(m.id.startswith(prefix) for prefix in args.skip)]
    if not chosen:
        raise SystemExit("no mutant matches --module/--only/--skip")
    if args.list:
        for m in chosen:
            print(f"{m.id:45s} {m.module:28s} {' '.join(m.tests)}" + (f"\n    equivalent: {m.equivalent}"
                                                                     if m.equivalent else ""))
        print(f"{len(chosen)} mutants")
        return 0

    start = time.perf_counter()
    results = []
    with tempfile.TemporaryDirectory(prefix="mutants-") as tmp:
        work = Path(tmp)
        copy_checkout(ROOT, work)
        timeouts: dict[tuple[str, ...], float] = defaultdict(lambda: args.timeout or 600.0)
        if not args.no_baseline:
            for tests in sorted({m.tests for m in chosen}):
                status, seconds, detail = run_tests(work, tests, args.timeout or 600.0, args.memory_gb)
                print(f"baseline {' '.join(tests)}: {status} in {seconds:.0f} s", flush=True)
                if status != "passed":
                    raise SystemExit(f"the unmutated tests do not pass, mutants would prove nothing: {detail}")
                timeouts[tests] = args.timeout or max(60.0, 5 * seconds)
        for i, m in enumerate(chosen, 1):
            path = work / m.file
            original = path.read_text()
            try:
                path.write_text(original.replace(m.old, m.new))
                status, seconds, detail = run_tests(work, m.tests, timeouts[m.tests], args.memory_gb)
            finally:
                path.write_text(original)
            results.append((m, status, seconds, detail))
            shown = {"failed": "killed", "timeout": "killed (timeout)", "passed": "SURVIVED"}[status]
            print(f"[{i}/{len(chosen)}] {m.id}: {shown} ({seconds:.0f} s) {detail[:100]}", flush=True)
    table = summarize(results)
    elapsed = time.perf_counter() - start
    footer = f"\n{len(results)} mutants in {elapsed / 60:.1f} min"
    print("\n" + table + footer)
    if args.out is not None:
        args.out.write_text(table + footer + "\n")
    unexplained = [m.id for m, status, _, _ in results if status == "passed" and not m.equivalent]
    if unexplained:
        print(f"survivors without an equivalence argument: {', '.join(unexplained)}")
    return 1 if unexplained else 0


if __name__ == "__main__":
    sys.exit(main())
