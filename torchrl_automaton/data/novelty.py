"""A count-based explorer for any env with a discrete ``position`` and discrete actions.

The built-in subgoal explorers (:func:`~torchrl_automaton.data.subgoal_explorer`) walk to the
cells that emit labels, which they read off a benchmark env's true kernel. A user's env has no
such kernel to read, only the protocol's keys. This explorer needs just ``position`` and
``label``. It counts the visits of every (context, position), where the *context* is the last
nonzero label of the episode so far (0 before any event), and remembers where each action last
led from each position. At each step it takes an action it has never taken from here, or else
the one whose remembered successor has the fewest visits in the current context (ties at
random), with an ε-random action now and then. The counts are shared by every row and every
episode of a collection run, so later episodes go where earlier ones did not, and the context
makes it explore the map again after each event: the label sequences RPNI needs (which events
happen in which order) come from exploring what follows each event.

Example:
    >>> import torch
    >>> from torchrl_automaton.data import NoveltyExplorer
    >>> explorer = NoveltyExplorer(num_positions=3, num_symbols=2, num_actions=2, epsilon=0.0)
    >>> gen = torch.Generator().manual_seed(0)
    >>> explorer.begin(torch.ones(1, dtype=torch.bool), gen)
    >>> first = explorer(torch.tensor([1]), gen)
    >>> explorer.observe(torch.tensor([1]), first, torch.tensor([0]), torch.tensor([1 + 2 * int(first) - 1]))
    >>> second = explorer(torch.tensor([1]), gen)
    >>> sorted([int(first), int(second)])  # from position 1, the untried action next
    [0, 1]
"""

from __future__ import annotations

import torch

from torchrl_automaton.data.policies import _check_probability

__all__ = ["NoveltyExplorer"]


class NoveltyExplorer:
    """An untried action, else the one towards the least-visited successor; see the module docstring.

    Args:
        num_positions: the number of discrete positions (``position`` lies in ``[0, n)``).
        num_symbols: the alphabet's size (labels lie in ``[0, n)``, 0 = nothing happened).
        num_actions: the number of discrete actions.
        epsilon: per-step probability of a uniform random action.

    The collection loop calls :meth:`begin` for rows that start an episode, ``explorer(position,
    generator)`` for the actions (indices ``[rows]``) and :meth:`observe` with each step's
    outcome.
    """

    def __init__(self, num_positions: int, num_symbols: int, num_actions: int, epsilon: float = 0.3) -> None:
        for name, value in (("num_positions", num_positions), ("num_symbols", num_symbols),
                            ("num_actions", num_actions)):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name} must be an int >= 1, got {value!r}")
        self.epsilon = _check_probability("epsilon", epsilon)
        self.num_positions, self.num_actions = num_positions, num_actions
        self.visits = torch.zeros(num_symbols, num_positions, dtype=torch.long)
        self.successor = torch.full((num_positions, num_actions), -1, dtype=torch.long)  # -1: never taken
        self.context = torch.zeros(0, dtype=torch.long)

    def begin(self, rows: torch.Tensor, generator: torch.Generator) -> None:
        """Rows where ``rows`` (bool ``[R]``) is set start an episode: their context is 0."""
        if self.context.numel() != rows.numel():
            self.context = torch.zeros(rows.numel(), dtype=torch.long)
        self.context = torch.where(rows, 0, self.context)

    def _check(self, position: torch.Tensor) -> None:
        if position.numel() and (int(position.min()) < 0 or int(position.max()) >= self.num_positions):
            raise ValueError(f"positions must lie in [0, {self.num_positions}), got "
                             f"[{int(position.min())}, {int(position.max())}]")

    def __call__(self, position: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        """Action indices ``[R]`` for the rows at ``position`` (long ``[R]``)."""
        self._check(position)
        successor = self.successor[position]                                      # [R, A]
        visits = self.visits[self.context.unsqueeze(1), successor.clamp_min(0)]   # [R, A]
        score = torch.where(successor < 0, -1, visits).double()
        # uniform noise below 1 breaks ties among the best actions and nothing else
        best = (score + torch.rand(score.shape, generator=generator, dtype=torch.float64)).argmin(-1)
        random = torch.randint(self.num_actions, best.shape, generator=generator)
        explore = torch.rand(best.shape, generator=generator) < self.epsilon
        return torch.where(explore, random, best)

    def observe(self, position: torch.Tensor, action: torch.Tensor, label: torch.Tensor,
                next_position: torch.Tensor) -> None:
        """Record each row's step: from ``position`` the ``action`` (indices) led to
        ``next_position`` and emitted ``label``."""
        self._check(next_position)
        self.successor[position, action.long()] = next_position
        self.context = torch.where(label != 0, label.long(), self.context)
        flat = self.context * self.num_positions + next_position
        self.visits.view(-1).index_add_(0, flat, torch.ones_like(flat))
