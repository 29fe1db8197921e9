"""The exact task-success probability of surrogate ⊗ DFA, for a tabular policy or the best one.

The surrogate is a small known MDP, so how well a teacher does in it need not be estimated
from a handful of greedy episodes: with ``T̂(s, a, s')``, the label law ``L̂(σ | s, a, s')`` and
the DFA, the probability of reaching an accepting automaton state within ``h`` steps obeys

    P_h(s, ω) = Σ_{s', σ} T̂(s, a, s') L̂(σ | s, a, s') · [1 if ω' accepting, 0 if ω' dead,
                                                         else P_{h−1}(s', ω')],   ω' = δ(ω, σ)

with ``a = π(s, ω)`` for a policy, or the maximum over ``a`` for the best achievable. The gap
between the two says how far a teacher is from what its surrogate allows (docs/training.md).

Each step of the recursion is one product of the joint law ``[S·A, S'·Σ]`` with ``[S'·Σ, Q]``;
the law is sparse wherever the counts are (``support="observed"``), so it is held in CSR form
when under a quarter of it is non-zero: a 500-state, 6-action model over 200 steps took 13 s
as a dense einsum, 0.5 s this way (docs/training.md).
"""

from __future__ import annotations

import warnings

import torch

from torchrl_automaton.automata import DFA
from torchrl_automaton.surrogate.transition_model import TransitionModel

__all__ = ["start_success", "success_probability"]

# Below this share of non-zero entries the joint law is multiplied in CSR form.
_SPARSE_DENSITY = 0.25


def success_probability(model: TransitionModel, dfa: DFA, horizon: int,
                        policy: torch.Tensor | None = None) -> torch.Tensor:
    """Probability of task success within ``horizon`` steps from every ``(s, ω)``: float64 ``[S, Q]``.

    Args:
        model: the surrogate's counts (its smoothed probabilities are used).
        dfa: the task automaton over the model's alphabet (same number of symbols).
        horizon: steps left, ≥ 1 (the surrogate episode's time limit).
        policy: long ``[S, Q]``, the action taken in each ``(s, ω)`` (a tabular teacher's
            ``table.argmax(-1)``); ``None`` for the maximum over policies.

    From the surrogate's start: ``model.start_distribution() @ p[:, 0]`` (ω starts at 0).

    Example:
        >>> import torch
        >>> from torchrl_automaton.automata import DFA
        >>> from torchrl_automaton.surrogate import TransitionModel, success_probability
        >>> # 2 states, 2 actions: from 0, action 1 reaches 1 half of the time and emits "goal"
        >>> model = TransitionModel.from_transitions(
        ...     states=torch.tensor([0, 0, 0]), actions=torch.tensor([0, 1, 1]),
        ...     next_states=torch.tensor([0, 0, 1]), labels=torch.tensor([0, 0, 1]),
        ...     starts=torch.tensor([0]), num_states=2, num_actions=2, alphabet=("none", "goal"))
        >>> dfa = DFA.from_transitions(2, ("none", "goal"), {(0, 1): 1}, accepting=[1])
        >>> success_probability(model, dfa, horizon=2)[0, 0].item()      # 1 − 0.5²
        0.75
        >>> success_probability(model, dfa, 2, policy=torch.zeros(2, 2, dtype=torch.long))[0, 0].item()
        0.0
    """
    if not isinstance(model, TransitionModel):
        raise TypeError(f"model must be a TransitionModel, got {type(model).__name__}")
    if not isinstance(dfa, DFA):
        raise TypeError(f"dfa must be a DFA, got {type(dfa).__name__}")
    if dfa.alphabet_size != len(model.alphabet):
        raise ValueError(f"dfa has {dfa.alphabet_size} symbols but the model's alphabet has {len(model.alphabet)}")
    if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
        raise ValueError(f"horizon must be an int >= 1, got {horizon!r}")
    S, A, Q = model.num_states, model.num_actions, dfa.num_states
    if policy is not None:
        if not isinstance(policy, torch.Tensor) or policy.dtype != torch.long or policy.shape != (S, Q):
            raise TypeError(f"policy must be a long tensor [{S}, {Q}] (an action per abstract state and "
                            f"automaton state), got {getattr(policy, 'dtype', type(policy).__name__)} "
                            f"{tuple(getattr(policy, 'shape', ()))}")
        if bool((policy < 0).any()) or bool((policy >= A).any()):
            raise ValueError(f"policy actions must lie in [0, {A - 1}]")
    # joint[s, a, s', σ] = T̂(s, a, s') · L̂(σ | s, a, s'), as a [S·A, S'·Σ] matrix
    joint = (model.probabilities().unsqueeze(-1) * model.label_probabilities()).reshape(S * A, -1)
    if joint.count_nonzero() < _SPARSE_DENSITY * joint.numel():
        with warnings.catch_warnings():  # "sparse CSR support is in beta": matmul is all it is used for
            warnings.simplefilter("ignore", UserWarning)
            joint = joint.to_sparse_csr()
    successor = dfa.delta.long()                                            # [Q, Σ]
    accepting, dead = dfa.accepting[successor], dfa.dead[successor]         # [Q, Σ]
    p = torch.zeros(S, Q, dtype=torch.float64)
    for _ in range(horizon):
        after = torch.where(accepting, 1.0, torch.where(dead, 0.0, p[:, successor]))  # [S', Q, Σ]
        by_action = (joint @ after.transpose(1, 2).reshape(-1, Q)).reshape(S, A, Q)
        p = by_action.max(1).values if policy is None else by_action.gather(1, policy.unsqueeze(1)).squeeze(1)
        # A probability: rows of the law sum to 1 only up to rounding, which would compound.
        p.clamp_(0.0, 1.0)
    return p


def start_success(model: TransitionModel, dfa: DFA, horizon: int, policy: torch.Tensor | None = None) -> float:
    """Probability of task success within ``horizon`` steps from the surrogate's start law.

    :func:`success_probability` weighted by ``model.start_distribution()``, in ``[0, 1]``: a sum
    over many start states can land a few ulps above 1 (1.0000000000000007 over 300 starts),
    which is rounding (each row of ``success_probability`` is already in ``[0, 1]`` and the
    law sums to 1 up to rounding), so it is clipped.

    Example:
        >>> import torch
        >>> from torchrl_automaton.automata import DFA
        >>> from torchrl_automaton.surrogate import TransitionModel, start_success
        >>> model = TransitionModel.from_transitions(
        ...     states=torch.tensor([0, 1]), actions=torch.tensor([0, 0]), next_states=torch.tensor([2, 2]),
        ...     labels=torch.tensor([1, 1]), starts=torch.tensor([0, 1, 1]), num_states=3, num_actions=1,
        ...     alphabet=("none", "goal"))
        >>> start_success(model, DFA.from_transitions(2, ("none", "goal"), {(0, 1): 1}, accepting=[1]), horizon=1)
        1.0
    """
    p = float(model.start_distribution() @ success_probability(model, dfa, horizon, policy)[:, 0])
    return min(max(p, 0.0), 1.0)
