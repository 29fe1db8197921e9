"""Continuous Dungeon Quest: the Dungeon Quest task on a 10.0 × 10.0 plane (paper §5).

Geometry
    ``position`` is ``(x, y)`` float ``[*B, 2]`` in ``[0, 10]²``, ``x`` to the right and ``y``
    *up*. The items are open discs of radius 0.5 centred on the cells where the 10×10 grid
    map draws them: grid cell ``(row, col)`` has centre ``(col + 0.5, 9.5 − row)``, so the map
    reads the same way up in both envs. The plane has no obstacles; the border clips.

Dynamics
    ``action`` ∈ ``[−1, 1]²`` (``Bounded``); the move is ``0.5 · a / max(1, ‖a‖)``, i.e. a step
    of Euclidean length at most 0.5 in the direction of ``a``. An action outside the box
    raises ``ValueError`` (nothing is silently clipped).

Labels (DESIGN "Labels are events")
    ``label`` is the item whose disc contains the new position but not the old one; moving
    inside a disc or leaving it emits 0. Only step end points count: a step whose segment
    merely cuts a disc's edge does not enter it.

Keys are those of :class:`~torchrl_automaton.envs.grid.GridEnv` except: ``position`` is the
float ``(x, y)`` above (not a cell index), ``observation`` is ``position / 10`` (float
``[*B, 2]`` in ``[0, 1]``), and the action is the float ``[*B, 2]`` above.
"""

from __future__ import annotations

import itertools
import math
from typing import Sequence

import torch
from tensordict import TensorDictBase
from torchrl.data import Bounded
from torchrl.envs import EnvBase

from torchrl_automaton.automata import DFA
from torchrl_automaton.domains import check_role
from torchrl_automaton.envs import dungeon_quest
from torchrl_automaton.envs.grid import GridLayout, GridStep, TaskTableEnv
from torchrl_automaton.envs.task import TaskTable
from torchrl_automaton.labelled_env import check_time_limit

__all__ = ["ContinuousDynamics", "ContinuousEnv", "make", "TIME_LIMIT"]

EXTENT, RADIUS, MAX_STEP = 10.0, 0.5, 0.5
_MARGIN = 0.01
#: default truncation, about 4× the optimal episode length (51 steps)
TIME_LIMIT = 200


class ContinuousDynamics:
    """Item discs, the task table and the vectorised transition (shared with the gym env).

    Example:
        >>> import torch
        >>> from torchrl_automaton.envs.continuous import ContinuousDynamics
        >>> from torchrl_automaton.envs import dungeon_quest
        >>> dyn = ContinuousDynamics.from_layout(dungeon_quest.layout("student"), dungeon_quest.task_table(), 200)
        >>> out = dyn.transition(dyn.start.view(1, 2), torch.zeros(1, dtype=torch.long),
        ...                      torch.zeros(1, dtype=torch.long), torch.tensor([[1.0, 0.0]]))
        >>> out.position.tolist()
        [[1.0, 9.5]]
    """

    def __init__(self, start: Sequence[float], centers: Sequence[Sequence[float]], symbols: Sequence[int],
                 task: TaskTable, time_limit: int, device: torch.device | str = "cpu"):
        self.device = torch.device(device)
        self.task, self.time_limit = task, check_time_limit(time_limit)
        self.start = torch.tensor(start, dtype=torch.float32, device=self.device)
        self.centers = torch.tensor(centers, dtype=torch.float32, device=self.device).reshape(-1, 2)
        self.symbols = torch.tensor(symbols, dtype=torch.long, device=self.device)
        gaps = torch.cdist(self.centers, self.centers) + 1e9 * torch.eye(len(self.centers), device=self.device)
        if len(self.centers) > 1 and gaps.min() < 2 * RADIUS:
            raise ValueError("item discs must not overlap (labels assume one disc at a time)")
        if (torch.linalg.norm(self.centers - self.start, dim=-1) < RADIUS).any():
            raise ValueError("the start must lie outside every item disc")
        self._sigma = len(task.alphabet)
        self._task_next = task.next_state.flatten().to(self.device)
        self._task_success = task.success.to(self.device)
        self._task_terminal = (task.success | task.failure).to(self.device)
        self.task_flags = task.flags.to(self.device)

    @classmethod
    def from_layout(cls, layout: GridLayout, task: TaskTable, time_limit: int,
                    device: torch.device | str = "cpu") -> "ContinuousDynamics":
        """Discs at the centres of a 10×10 grid map's labelled cells, start at its start cell."""
        if (layout.height, layout.width) != (10, 10):
            raise ValueError(f"the continuous plane mirrors a 10×10 map, got {layout.height}×{layout.width}")
        sym = {name: i for i, name in enumerate(task.alphabet)}
        items = sorted(layout.symbols.items())
        centers = [_cell_center(rc) for rc, _ in items]
        return cls(_cell_center(layout.start), centers, [sym[name] for _, name in items], task, time_limit, device)

    def observe(self, position: torch.Tensor) -> torch.Tensor:
        """Float ``[..., 2]`` observation of positions ``[..., 2]``: the position scaled into ``[0, 1]²``."""
        return position / EXTENT

    def inside(self, position: torch.Tensor) -> torch.Tensor:
        """Bool ``[..., I]``: is each position strictly inside each item disc."""
        diff = position.unsqueeze(-2) - self.centers
        return (diff * diff).sum(-1) < RADIUS * RADIUS

    def transition(self, position: torch.Tensor, task_state: torch.Tensor, elapsed: torch.Tensor,
                   action: torch.Tensor):
        """One step for every element; ``position``/``action`` ``[..., 2]``, the rest ``[...]``."""
        norm = torch.linalg.vector_norm(action, dim=-1, keepdim=True).clamp_min(1.0)
        new_pos = (position + action * (MAX_STEP / norm)).clamp(0.0, EXTENT)
        entered = self.inside(new_pos) & ~self.inside(position)
        # discs are disjoint, so at most one entry per step: the sum picks its symbol
        label = (entered.long() * self.symbols).sum(-1)
        shape = label.shape
        new_task = self._task_next.index_select(0, (task_state * self._sigma + label).reshape(-1))
        terminated = self._task_terminal.index_select(0, new_task).view(shape)
        success = self._task_success.index_select(0, new_task).view(shape)
        new_task = new_task.view(shape)
        elapsed = elapsed + 1
        truncated = (elapsed >= self.time_limit) & ~terminated
        return GridStep(new_pos, label, new_task, elapsed, success, terminated, truncated)

    def flags_of(self, task_state: torch.Tensor) -> torch.Tensor:
        """Bool ``[..., k]`` progress bits of task states ``[...]``."""
        return self.task_flags.index_select(0, task_state.reshape(-1)).view(*task_state.shape, -1)


def _cell_center(rowcol: tuple[int, int]) -> tuple[float, float]:
    row, col = rowcol
    return (col + 0.5, EXTENT - 0.5 - row)


class ContinuousEnv(TaskTableEnv):
    """Batched continuous Dungeon Quest (see the module docstring for geometry and keys).

    Build it with ``make_env("dungeon_quest_continuous")``.

    Example:
        >>> import torch
        >>> from torchrl.envs.utils import check_env_specs
        >>> from torchrl_automaton.envs import make_env
        >>> env = make_env("dungeon_quest_continuous", batch_size=[3], seed=0)
        >>> check_env_specs(env)
        >>> td = env.reset()
        >>> td["action"] = torch.tensor([[1.0, 0.0], [0.0, -1.0], [1.0, 1.0]])
        >>> env.step(td)["next", "position"]
        tensor([[1.0000, 9.5000],
                [0.5000, 9.0000],
                [0.8536, 9.8536]])
    """

    def __init__(
        self,
        dynamics: ContinuousDynamics,
        dfa: DFA,
        *,
        batch_size: int | Sequence[int] = (1,),
        device: torch.device | str = "cpu",
        seed: int | None = None,
        random_start: bool = False,
        name: str = "dungeon_quest_continuous",
    ) -> None:
        super().__init__(device=device, batch_size=batch_size)
        if dynamics.device != self.device:
            raise ValueError(f"dynamics live on {dynamics.device}, the env on {self.device}")
        self.dynamics, self._dfa, self.name = dynamics, dfa, name
        self.random_start = bool(random_start)
        B, dev = self.batch_size, self.device
        self._init_task_env(observation=Bounded(0.0, 1.0, shape=(*B, 2), dtype=torch.float32, device=dev),
                            position=Bounded(0.0, EXTENT, shape=(*B, 2), dtype=torch.float32, device=dev),
                            action=Bounded(-1.0, 1.0, shape=(*B, 2), dtype=torch.float32, device=dev), seed=seed)

    @property
    def extent(self) -> float:
        """Side of the square plane."""
        return EXTENT

    def discretize(self, position: torch.Tensor, grid_shape: tuple[int, int] = (10, 10)) -> torch.Tensor:
        """Flat cell index ``[...]`` of float positions ``[..., 2]`` on an ``H × W`` grid laid
        over the plane, row 0 at the top (``y`` near 10), as in the grid envs."""
        H, W = grid_shape
        position = torch.as_tensor(position, dtype=torch.float32, device=self.device)
        col = (position[..., 0] * (W / EXTENT)).floor().long().clamp(0, W - 1)
        row = ((EXTENT - position[..., 1]) * (H / EXTENT)).floor().long().clamp(0, H - 1)
        return row * W + col

    def next_position(self, position: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The true deterministic kernel on float positions ``[..., 2]``."""
        position = torch.as_tensor(position, dtype=torch.float32, device=self.device)
        action = torch.as_tensor(action, dtype=torch.float32, device=self.device)
        zeros = torch.zeros(position.shape[:-1], dtype=torch.long, device=self.device)
        return self.dynamics.transition(position, zeros, zeros, action).position

    def optimal_episode_length(self) -> int:
        """Fewest steps of a successful episode from the start (see :func:`plan_through_discs`).

        Raises ``RuntimeError`` if the search's lower bound does not certify its plan optimal.
        """
        actions, lower = self._optimal()
        if lower != len(actions):
            raise RuntimeError(f"search bounds disagree ({lower} <= optimum <= {len(actions)}); refine the lattice")
        return len(actions)

    def optimal_actions(self) -> torch.Tensor:
        """Float ``[T, 2]``: one shortest successful action sequence found by the search."""
        return self._optimal()[0].clone()

    def _optimal(self) -> tuple[torch.Tensor, int]:
        if "_plan" not in self.__dict__:
            self.__dict__["_plan"] = _optimal_plan(self.dynamics, self._dfa)
        return self.__dict__["_plan"]

    def render(self, tensordict: TensorDictBase | None = None, index: int = 0, mode: str = "rgb_array"):
        """Draw the plane with the agent of batch row ``index`` (``"rgb_array"`` or ``"text"``)."""
        from torchrl_automaton.envs.render import render_continuous

        agent = self.dynamics.start if tensordict is None else tensordict.get("position").reshape(-1, 2)[index]
        return render_continuous(self.dynamics, self.alphabet, agent=tuple(agent.tolist()), mode=mode)

    # ------------------------------------------------------------------ EnvBase
    def _start(self) -> dict[str, torch.Tensor]:
        B, dyn = self.batch_size, self.dynamics
        if self.random_start:
            position = torch.empty((*B, 2), device=self.device)
            todo = torch.ones(B, dtype=torch.bool, device=self.device)
            # rejection sampling: a random start never lies inside an item disc
            while todo.any():
                position[todo] = torch.rand((int(todo.sum()), 2), generator=self._rng, device=self.device) * EXTENT
                todo = dyn.inside(position).any(-1)
        else:
            position = dyn.start.expand(*B, 2).clone()
        return {"position": position, "observation": dyn.observe(position)}

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        self._check_full_step(tensordict)
        action = tensordict.get("action")
        if not action.is_floating_point():
            raise TypeError(f"{self.name}: action must be a float tensor, got dtype {action.dtype}")
        if action.shape != (*self.batch_size, 2):
            raise ValueError(f"{self.name}: action must have shape {(*self.batch_size, 2)}, got {tuple(action.shape)}")
        lo, hi = torch.aminmax(action)
        lo, hi = lo.item(), hi.item()
        if not (-1.0 <= lo and hi <= 1.0):  # also catches NaN
            raise ValueError(f"{self.name}: action components must lie in [-1, 1], got range [{lo}, {hi}]")
        return self._task_output(self.dynamics.transition(
            tensordict.get("position"), tensordict.get("task_state"), tensordict.get("elapsed_steps"), action))


def plan_through_discs(start: torch.Tensor, discs: list[torch.Tensor], avoid: torch.Tensor | None,
                       spacing: float = 0.04) -> tuple[int, int, list[torch.Tensor]]:
    """Fewest steps (each at most 0.5 long) whose end points enter each disc in turn.

    Dynamic programming over waypoints on a lattice of ``spacing`` inside each disc, a leg
    between waypoints costing ``ceil(length / 0.5)`` steps; legs before the last must keep
    clear of the ``avoid`` disc. Returns ``(steps, lower_bound, waypoints)``: the waypoints
    achieve ``steps``; ``lower_bound`` is the same program with every leg shortened by twice
    the lattice's covering radius, which no path through the open discs can beat. When they
    are equal (as on the shipped map), ``steps`` is the exact optimum.

    Example:
        >>> import torch
        >>> from torchrl_automaton.envs.continuous import plan_through_discs
        >>> steps, lower, _ = plan_through_discs(torch.tensor([0.0, 0.0]), [torch.tensor([2.0, 0.0])], None)
        >>> steps, lower  # x > 1.5 needs 4 steps of at most 0.5
        (4, 4)
    """
    offsets = torch.arange(-RADIUS, RADIUS + spacing / 2, spacing, dtype=torch.float64)
    lattice = torch.cartesian_prod(offsets, offsets)
    # keep waypoints a margin inside the rim so float32 replay still lands inside the disc
    lattice = lattice[(lattice * lattice).sum(-1) < (RADIUS - _MARGIN) ** 2]
    # every point of an open disc lies within `cover` of a lattice point
    cover = spacing / math.sqrt(2) + _MARGIN
    points = [c.double() + lattice for c in discs]
    start = start.double().view(1, 2)
    upper, back = None, []
    lower = None
    for i, dst in enumerate(points):
        src = start if i == 0 else points[i - 1]
        dist = torch.cdist(src, dst)
        slack = cover if i == 0 else 2 * cover
        up = torch.ceil(dist / MAX_STEP - 1e-9).clamp_min(1)
        if avoid is not None and i < len(points) - 1:
            up = torch.where(_segment_hits(src, dst, avoid.double()), torch.inf, up)
        low = torch.ceil((dist - slack) / MAX_STEP - 1e-9).clamp_min(1)
        if i == 0:
            upper, lower = up[0], low[0]
        else:
            upper, arg = (upper.unsqueeze(1) + up).min(0)
            lower = (lower.unsqueeze(1) + low).min(0).values
            back.append(arg)
    best = int(upper.argmin())
    chosen = [best]
    for arg in reversed(back):
        chosen.append(int(arg[chosen[-1]]))
    waypoints = [points[i][j] for i, j in enumerate(reversed(chosen))]
    return int(upper[best]), int(lower.min()), waypoints


def _segment_hits(src: torch.Tensor, dst: torch.Tensor, center: torch.Tensor) -> torch.Tensor:
    """Bool ``[S, D]``: does segment ``src[s] → dst[d]`` come within the radius of ``center``."""
    a = center.view(1, 1, 2)
    seg = dst.unsqueeze(0) - src.unsqueeze(1)
    rel = a - src.unsqueeze(1)
    t = ((rel * seg).sum(-1) / (seg * seg).sum(-1).clamp_min(1e-12)).clamp(0, 1)
    gap = rel - t.unsqueeze(-1) * seg
    return (gap * gap).sum(-1) <= RADIUS * RADIUS


def _optimal_plan(dyn: ContinuousDynamics, dfa: DFA) -> tuple[torch.Tensor, int]:
    """Best plan over every order of item discs that the task automaton accepts."""
    centers = dyn.centers.cpu()
    symbols = dyn.symbols.cpu().tolist()
    dragon = [i for i, s in enumerate(symbols) if dfa.alphabet[s] == "dragon"]
    best: tuple[int, int, list[torch.Tensor]] | None = None
    lower = None
    # orders of distinct discs suffice: revisiting a disc only lengthens a path
    for n in range(1, len(symbols) + 1):
        for order in itertools.permutations(range(len(symbols)), n):
            if not bool(dfa.accepts([[symbols[i] for i in order]])[0]) or any(i in dragon for i in order[:-1]):
                continue
            avoid = centers[dragon[0]] if dragon else None
            found = plan_through_discs(dyn.start.cpu(), [centers[i] for i in order], avoid)
            if best is None or found[0] < best[0]:
                best = found
            lower = found[1] if lower is None else min(lower, found[1])
    if best is None:
        raise ValueError("the task cannot be completed")
    waypoints = best[2]
    actions, here = [], dyn.start.cpu().double()
    for w in waypoints:
        k = max(1, math.ceil(float(torch.linalg.norm(w - here)) / MAX_STEP - 1e-9))
        move = ((w - here) / k / MAX_STEP).clamp(-1.0, 1.0)
        actions += [move] * k
        here = w
    return torch.stack(actions).float(), lower


def make(role: str = "student", *, time_limit: int | None = None, device: torch.device | str = "cpu",
         **kwargs) -> EnvBase:
    """Continuous Dungeon Quest; ``role="teacher"`` gives the 5×5 grid teacher of Dungeon Quest.

    The paper's continuous-to-discrete transfer trains the teacher on the same abstract
    grid as in the discrete case, so the teacher is the discrete env (same alphabet and DFA).

    Example:
        >>> from torchrl_automaton.envs import continuous
        >>> env = continuous.make(batch_size=[2])
        >>> env.alphabet, env.time_limit
        (('none', 'key', 'chest', 'shield', 'dragon'), 200)
    """
    if check_role(role) == "teacher":
        return dungeon_quest.make("teacher", time_limit=time_limit, device=device, **kwargs)
    dyn = ContinuousDynamics.from_layout(dungeon_quest.layout("student"), dungeon_quest.task_table(),
                                         TIME_LIMIT if time_limit is None else time_limit, device)
    return ContinuousEnv(dyn, dungeon_quest.task_dfa(), device=device, **kwargs)
