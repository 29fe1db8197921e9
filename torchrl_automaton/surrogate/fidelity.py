"""How close T̂ is to the truth, for grid envs whose true kernel is known.

The true *abstract* kernel of a grid env under φ_s is the fine kernel pushed through φ_s with
fine cells weighted uniformly inside each abstract state (over the cells reachable from the
start):  T(s̄, a, s̄') = |{c ∈ s̄ : φ_s(next(c, a)) = s̄'}| / |s̄|. For the identity abstraction
this is the env's deterministic kernel. Under a coarsening, T̂ converges instead to the same
push-forward weighted by the behaviour policy's occupancy of the fine cells, so its distance to
the uniform-weight kernel has a floor that more data does not remove (docs/surrogate.md).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import torch
from torchrl.envs import EnvBase

from torchrl_automaton.surrogate.abstraction import Abstraction, Identity
from torchrl_automaton.surrogate.transition_model import TransitionModel

__all__ = ["KernelFidelity", "kernel_fidelity", "true_abstract_kernel"]


def true_abstract_kernel(
    env: EnvBase, state_abstraction: Abstraction | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(kernel, defined)``: float64 ``[S, A, S]`` true abstract kernel of a ``GridEnv`` and
    bool ``[S]``, the abstract states holding at least one reachable cell (the kernel's rows
    for other states are zero).

    Example:
        >>> from torchrl_automaton.envs import make_env
        >>> from torchrl_automaton.surrogate import GridCoarsening, true_abstract_kernel
        >>> env = make_env("dungeon_quest")
        >>> kernel, defined = true_abstract_kernel(env, GridCoarsening((10, 10), 2))
        >>> # coarse (0, 0) holds 3 free cells; moving right, only (0, 1) leaves it
        >>> kernel.shape, [round(p, 3) for p in kernel[0, 3, :3].tolist()]
        (torch.Size([25, 4, 25]), [0.667, 0.333, 0.0])
    """
    base = getattr(env, "base_env", env)
    # a grid env's known kernel: its transition table and reachable layout (GridEnv's; surrogate/
    # does not import envs/)
    if not callable(getattr(base, "transition_table", None)) or not hasattr(base, "layout"):
        raise TypeError(f"true_abstract_kernel needs a GridEnv (known kernel), got {type(base).__name__}")
    phi = Identity(base.num_cells, base.grid_shape) if state_abstraction is None else state_abstraction
    nxt = base.transition_table().cpu()
    W = base.grid_shape[1]
    cells = torch.tensor(sorted(r * W + c for r, c in base.layout.reachable()), dtype=torch.long)
    S, A = phi.size, nxt.shape[1]
    src = phi(cells).repeat_interleave(A)
    act = torch.arange(A).repeat(len(cells))
    dst = phi(nxt[cells].reshape(-1))
    hits = torch.zeros(S * A * S, dtype=torch.float64)
    hits.index_add_(0, (src * A + act) * S + dst, torch.ones(len(src), dtype=torch.float64))
    hits = hits.view(S, A, S)
    total = hits.sum(-1, keepdim=True)
    return hits / total.clamp_min(1), total.squeeze(-1)[:, 0] > 0


@dataclass(frozen=True)
class KernelFidelity:
    """Distances between T̂ and the true kernel over the pairs ``(s, a)`` the truth defines
    (what :func:`kernel_fidelity` returns).

    Attributes:
        pairs: number of defined pairs ``(s, a)``.
        visited: how many of them the data visits.
        unvisited_fraction: ``1 − visited / pairs``.
        tv_mean, tv_max: mean / largest total-variation distance ``½ Σ_s' |T̂ − T|`` over the
            visited pairs (``nan`` when none is visited).

    Example:
        >>> from torchrl_automaton.surrogate import KernelFidelity
        >>> KernelFidelity(pairs=4, visited=3, unvisited_fraction=0.25, tv_mean=0.1, tv_max=0.2).to_dict()["visited"]
        3
    """

    pairs: int
    visited: int
    unvisited_fraction: float
    tv_mean: float
    tv_max: float

    def to_dict(self) -> dict[str, float]:
        """Plain dict."""
        return asdict(self)


def kernel_fidelity(
    model: TransitionModel, kernel: torch.Tensor, defined: torch.Tensor | None = None
) -> KernelFidelity:
    """Compare ``model.probabilities()`` with a true kernel ``[S, A, S]`` (see :func:`true_abstract_kernel`).

    Example:
        >>> from torchrl_automaton.data import collect_dataset
        >>> from torchrl_automaton.envs import make_env
        >>> from torchrl_automaton.surrogate import TransitionModel, kernel_fidelity, true_abstract_kernel
        >>> data = collect_dataset("dungeon_quest", "teacher", num_episodes=200, batch_size=200)
        >>> model = TransitionModel.from_dataset(data)           # identity, alpha = 0
        >>> report = kernel_fidelity(model, *true_abstract_kernel(make_env("dungeon_quest", "teacher")))
        >>> report.tv_max, report.pairs                          # deterministic env: exact
        (0.0, 92)
    """
    if not isinstance(model, TransitionModel):
        raise TypeError(f"model must be a TransitionModel, got {type(model).__name__}")
    shape = (model.num_states, model.num_actions, model.num_states)
    if tuple(kernel.shape) != shape:
        raise ValueError(f"kernel must have shape {shape} (the model's), got {tuple(kernel.shape)}")
    defined_pairs = (kernel.sum(-1) > 0) if defined is None else defined.view(-1, 1).expand(shape[:2])
    visited = model.visited & defined_pairs
    tv = 0.5 * (model.probabilities() - kernel.double()).abs().sum(-1)
    pairs, seen = int(defined_pairs.sum()), int(visited.sum())
    return KernelFidelity(
        pairs=pairs,
        visited=seen,
        unvisited_fraction=1.0 - seen / pairs if pairs else float("nan"),
        tv_mean=float(tv[visited].mean()) if seen else float("nan"),
        tv_max=float(tv[visited].max()) if seen else float("nan"),
    )
