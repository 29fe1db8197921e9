"""The planned teacher: value iteration in surrogate ⊗ DFA with the product reward.

A tabular surrogate is a known MDP: ``T̂(s, a, s')``, the label law ``L̂(σ | s, a, s')`` and the
DFA give the product MDP over ``(s, ω)``, and the product reward is a table over ``(ω, σ)`` (the
env's :class:`~torchrl_automaton.transforms.AutomatonTransform` transitions and termination and
its :class:`~torchrl_automaton.transforms.ProductReward`, so the teacher optimises exactly what
an agent in that env is trained on). Value iteration solves it:

    Q(s, ω, a) = Σ_{s', σ} T̂(s, a, s') L̂(σ | s, a, s') · (r(ω, σ) + γ · [ω' not terminal] · max_a' Q(s', ω', a'))

with ``ω' = δ(ω, σ)``; termination comes from the DFA (accept/dead), as in the surrogate env. The
time limit truncates episodes, which a discounted value ignores, as the Q-learning teacher's
bootstrapped targets do. Iteration stops when the largest change is below ``tolerance``.

The distillation source needs a visitation to average over (``Q_avg[ω, σ]`` is a mean over the
teacher's experience): :func:`planned_experience` rolls the planned table out ε-greedily in the
surrogate, the experience a Q-learning teacher would have had at its final ε, and
:meth:`AutomatonQ.from_experience` averages ``Q*(s, ω, a_taken)`` over it as it does for a
learned teacher.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase

from torchrl_automaton.surrogate import TransitionModel
from torchrl_automaton.transforms import AutomatonTransform, ProductReward

__all__ = ["planned_experience", "value_iteration"]


def value_iteration(model: TransitionModel, automaton: AutomatonTransform, reward: ProductReward, gamma: float,
                    *, tolerance: float = 1e-6, max_iterations: int = 100_000) -> torch.Tensor:
    """Optimal ``Q(s, ω, a)`` of surrogate ⊗ DFA under the product reward ``reward``: float32 ``[S, Q, A]``.

    Args:
        model: the surrogate's counts (its smoothed probabilities are used).
        automaton: an :class:`AutomatonTransform` over the model's alphabet: its transition and
            termination tables (e.g. ``find_automaton_transform(env)`` of the teacher's env).
        reward: the :class:`ProductReward` over the same DFA (e.g. ``find_product_reward(env)``).
        gamma: the discount, in ``[0, 1)``.
        tolerance: stop when no entry changes by more than this (the values are then within
            ``tolerance · γ / (1 − γ)`` of the fixed point).
        max_iterations: give up with ``ValueError`` past this many sweeps.

    Example:
        >>> import torch
        >>> from torchrl_automaton.automata import DFA
        >>> from torchrl_automaton.surrogate import TransitionModel
        >>> from torchrl_automaton.transforms import AutomatonTransform, ProductReward
        >>> # from 0, action 1 reaches 1 and emits "goal"; action 0 stays
        >>> model = TransitionModel.from_transitions(
        ...     states=torch.tensor([0, 0]), actions=torch.tensor([0, 1]), next_states=torch.tensor([0, 1]),
        ...     labels=torch.tensor([0, 1]), starts=torch.tensor([0]), num_states=2, num_actions=2,
        ...     alphabet=("none", "goal"))
        >>> dfa = DFA.from_transitions(2, ("none", "goal"), {(0, 1): 1}, accepting=[1])
        >>> reward = ProductReward(dfa, 0.9, shaping=False, step_cost=0.1)
        >>> value_iteration(model, AutomatonTransform(dfa), reward, 0.9)[0, 0].tolist()  # stay: −0.1 + 0.9·1; go: 1
        [0.800000011920929, 1.0]
    """
    if not isinstance(model, TransitionModel):
        raise TypeError(f"model must be a TransitionModel, got {type(model).__name__}")
    if not isinstance(automaton, AutomatonTransform):
        raise TypeError(f"automaton must be an AutomatonTransform, got {type(automaton).__name__}")
    if not isinstance(reward, ProductReward):
        raise TypeError(f"reward must be a ProductReward (e.g. find_product_reward(env)), got {type(reward).__name__}")
    if reward.dfa != automaton.dfa:
        raise ValueError("reward and automaton must be over the same DFA")
    if tuple(model.alphabet) != automaton.dfa.alphabet:
        raise ValueError(f"the model's symbols {tuple(model.alphabet)} are not the DFA's {automaton.dfa.alphabet} "
                         "(matched by name)")
    if isinstance(gamma, bool) or not isinstance(gamma, (int, float)) or not 0.0 <= gamma < 1.0:
        raise ValueError(f"gamma must be a number in [0, 1), got {gamma!r}")
    if not (isinstance(tolerance, (int, float)) and math.isfinite(tolerance) and tolerance > 0):
        raise ValueError(f"tolerance must be a finite number > 0, got {tolerance!r}")
    Q, S = automaton.num_states, automaton.num_symbols
    successor = automaton.next_state_table.view(Q, S)
    reward_of = reward.symbol_table(successor).double()                        # r(ω, δ(ω, σ)) [Q, Σ]
    keep = (~automaton.terminal_table.view(Q, S)).double()
    n, A = model.num_states, model.num_actions
    # joint[s·A + a, s'·Σ + σ] = T̂(s, a, s') · L̂(σ | s, a, s'): one matrix product per sweep
    joint = (model.probabilities().unsqueeze(-1) * model.label_probabilities()).reshape(n * A, n * S)
    expected_reward = (joint.view(n * A, n, S).sum(1) @ reward_of.T).view(n, A, Q).transpose(1, 2)  # [S, Q, A]
    q = torch.zeros(n, Q, A, dtype=torch.float64)
    for _ in range(max_iterations):
        value = q.max(-1).values                                                   # [S', Q]
        after = (value[:, successor] * keep).transpose(1, 2).reshape(n * S, Q)     # [S'·Σ, Q]
        new = expected_reward + gamma * (joint @ after).view(n, A, Q).transpose(1, 2)
        change = float((new - q).abs().max())
        q = new
        if change <= tolerance:
            return q.float()
    raise ValueError(f"value iteration did not converge to {tolerance} in {max_iterations} sweeps (last change "
                     f"{change:.3g})")


def planned_experience(env: EnvBase, table: torch.Tensor, frames: int, epsilon: float, seed: int) -> TensorDictBase:
    """``frames`` transitions of the ε-greedy policy of ``table`` in ``env``, flat ``[≥ frames]``.

    ``env`` is a batched surrogate ⊗ DFA (``position`` and ``automaton_state`` in its
    observations, a ``Categorical`` action); episodes restart where they end. The actions'
    randomness comes from a generator seeded with ``seed``: the same seed gives the same data.
    """
    if not 0.0 <= epsilon <= 1.0:
        raise ValueError(f"epsilon must lie in [0, 1], got {epsilon}")
    if isinstance(frames, bool) or not isinstance(frames, int) or frames < 1:
        raise ValueError(f"frames must be an int >= 1, got {frames!r}")
    generator = torch.Generator().manual_seed(seed)
    num_actions = table.shape[-1]

    def policy(td: TensorDictBase) -> TensorDictBase:
        greedy = table[td["position"], td["automaton_state"]].argmax(-1)
        explore = torch.rand(greedy.shape, generator=generator) < epsilon
        random = torch.randint(num_actions, greedy.shape, generator=generator)
        td["action"] = torch.where(explore, random, greedy)
        return td

    env.set_seed(seed)
    steps = -(-frames // env.batch_size.numel())
    return env.rollout(steps, policy, break_when_any_done=False).reshape(-1)
