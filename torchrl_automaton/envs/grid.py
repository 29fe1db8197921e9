"""The grid engine: one batched, fully vectorised TorchRL env for every ASCII grid map.

Geometry
    A map is ``H`` rows by ``W`` columns; row 0 is the *top* line of the ASCII drawing. The
    flat cell index (the ``position`` key) is ``row * W + col``. Actions are ``0`` up (row − 1),
    ``1`` down (row + 1), ``2`` left (col − 1), ``3`` right (col + 1); a move into the border,
    into a blocked cell (``#``) or through a wall between two cells leaves the agent in place.

Two ASCII formats (see :class:`GridLayout`)
    * plain: one character per cell;
    * walled: a ``(2H+1) × (2W+1)`` drawing whose odd lines/columns are cells and whose other
      characters are thin walls (``|``, ``-``) or openings (space) between cells. OfficeWorld
      uses it, since its walls lie *between* cells as in the reward machines code.

Step semantics (DESIGN "Labels are events")
    ``label`` is the symbol of the cell the agent entered on this step, ``0`` if it did not
    move. Task progress is a gather in a :class:`~torchrl_automaton.envs.task.TaskTable`;
    reaching its success state gives reward ``+1`` and terminates, reaching its failure state
    terminates with reward 0, and the step that reaches ``time_limit`` without either is
    truncated.
"""

from __future__ import annotations

import textwrap
from collections import deque
from dataclasses import dataclass, field
from typing import Mapping, Sequence

import torch
from tensordict import TensorDictBase
from torchrl.data import Binary, Bounded, Categorical, OneHot, TensorSpec

from torchrl_automaton.automata import DFA
from torchrl_automaton.envs.task import TaskTable
from torchrl_automaton.labelled_env import LabelledEnvBase, check_time_limit

__all__ = ["ACTIONS", "GridLayout", "GridDynamics", "GridEnv", "TaskTableEnv"]

#: Action names in index order; the deltas are (row, col).
ACTIONS: tuple[str, ...] = ("up", "down", "left", "right")
_DELTAS = ((-1, 0), (1, 0), (0, -1), (0, 1))

_FLOOR, _BLOCK, _START = ".", "#", "@"


@dataclass(frozen=True, eq=False)
class GridLayout:
    """A fixed grid map: size, blocked cells, thin walls, labelled cells and the start.

    Build one from an ASCII drawing with :meth:`from_ascii` (one character per cell) or
    :meth:`from_walled_ascii` (walls between cells). ``.`` is floor, ``#`` a blocked cell,
    ``@`` the start (an unlabelled floor cell); every other character must be in ``legend``,
    which maps it to the name of the event its cell emits when entered.

    Example:
        >>> from torchrl_automaton.envs.grid import GridLayout
        >>> layout = GridLayout.from_ascii('''
        ...     @.K
        ...     .#D
        ... ''', legend={"K": "key", "D": "door"})
        >>> layout.height, layout.width, layout.start, layout.symbols[(0, 2)]
        (2, 3, (0, 0), 'key')
        >>> layout.blocked
        frozenset({(1, 1)})
    """

    height: int
    width: int
    start: tuple[int, int]
    blocked: frozenset[tuple[int, int]]
    symbols: Mapping[tuple[int, int], str]
    #: forbidden moves ``(row, col, action)`` besides the border and blocked cells
    walls: frozenset[tuple[int, int, int]] = field(default_factory=frozenset)
    #: the character each labelled cell was drawn with, for text rendering
    glyphs: Mapping[tuple[int, int], str] = field(default_factory=dict)

    @classmethod
    def from_ascii(cls, drawing: str, legend: Mapping[str, str]) -> "GridLayout":
        """Parse a plain map: every character is one cell (leading indentation is ignored)."""
        lines = _lines(drawing)
        width = len(lines[0])
        if any(len(line) != width for line in lines):
            raise ValueError(f"map rows must all have {width} characters, got {[len(line) for line in lines]}")
        cells = {(r, c): ch for r, line in enumerate(lines) for c, ch in enumerate(line)}
        return cls._from_cells(len(lines), width, cells, legend, frozenset())

    @classmethod
    def from_walled_ascii(cls, drawing: str, legend: Mapping[str, str]) -> "GridLayout":
        """Parse a walled map: a ``(2H+1) × (2W+1)`` drawing.

        Cell ``(r, c)`` is the character at line ``2r+1``, column ``2c+1``. The character at
        line ``2r+1``, column ``2c+2`` is ``|`` if a wall separates ``(r, c)`` from
        ``(r, c+1)`` and a space otherwise; the one at line ``2r+2``, column ``2c+1`` is ``-``
        if a wall separates ``(r, c)`` from ``(r+1, c)``. Other positions (``+``) are
        decoration.
        """
        lines = _lines(drawing)
        if len(lines) % 2 == 0 or any(len(line) != len(lines[0]) for line in lines) or len(lines[0]) % 2 == 0:
            raise ValueError("a walled map must be (2H+1) lines of (2W+1) characters each")
        height, width = len(lines) // 2, len(lines[0]) // 2
        cells = {(r, c): lines[2 * r + 1][2 * c + 1] for r in range(height) for c in range(width)}
        walls = set()
        for r in range(height):
            for c in range(width):
                if c + 1 < width and _wall(lines[2 * r + 1][2 * c + 2], "|", (r, c, "vertical")):
                    walls |= {(r, c, 3), (r, c + 1, 2)}
                if r + 1 < height and _wall(lines[2 * r + 2][2 * c + 1], "-", (r, c, "horizontal")):
                    walls |= {(r, c, 1), (r + 1, c, 0)}
        return cls._from_cells(height, width, cells, legend, frozenset(walls))

    @classmethod
    def _from_cells(cls, height, width, cells, legend, walls) -> "GridLayout":
        reserved = set(legend) & {_FLOOR, _BLOCK, _START, " ", "|", "-", "+"}
        if reserved:
            raise ValueError(f"legend characters {sorted(reserved)} are reserved for the map syntax")
        starts = [rc for rc, ch in cells.items() if ch == _START]
        if len(starts) != 1:
            raise ValueError(f"a map needs exactly one start '@', found {len(starts)}")
        unknown = sorted({ch for ch in cells.values() if ch not in legend and ch not in (_FLOOR, _BLOCK, _START)})
        if unknown:
            raise ValueError(f"map characters {unknown} are not in the legend {sorted(legend)}")
        symbols = {rc: legend[ch] for rc, ch in cells.items() if ch in legend}
        glyphs = {rc: ch for rc, ch in cells.items() if ch in legend}
        blocked = frozenset(rc for rc, ch in cells.items() if ch == _BLOCK)
        return cls(height, width, starts[0], blocked, symbols, walls, glyphs)

    @property
    def num_cells(self) -> int:
        """``H * W`` (blocked cells included: the flat index covers the whole rectangle)."""
        return self.height * self.width

    def move(self, row: int, col: int, action: int) -> tuple[int, int]:
        """Where ``action`` takes the agent from ``(row, col)`` (the reference, scalar rule)."""
        if (row, col, action) in self.walls:
            return row, col
        dr, dc = _DELTAS[action]
        r, c = row + dr, col + dc
        if not (0 <= r < self.height and 0 <= c < self.width) or (r, c) in self.blocked:
            return row, col
        return r, c

    def reachable(self) -> set[tuple[int, int]]:
        """Cells reachable from the start."""
        seen, queue = {self.start}, deque([self.start])
        while queue:
            rc = queue.popleft()
            for a in range(4):
                nxt = self.move(*rc, a)
                if nxt not in seen:
                    seen.add(nxt)
                    queue.append(nxt)
        return seen

    def to_text(self, agent: tuple[int, int] | None = None) -> str:
        """The map as text in the format it was drawn in (``@`` start, ``A`` the agent).

        Without an agent, parsing the text with the same legend gives back this layout.
        """
        glyph = {rc: _BLOCK for rc in self.blocked} | dict(self.glyphs) | {self.start: _START}
        cell = lambda r, c: "A" if (r, c) == agent else glyph.get((r, c), _FLOOR)  # noqa: E731
        H, W = self.height, self.width
        if not self.walls:
            return "\n".join("".join(cell(r, c) for c in range(W)) for r in range(H))
        g = [[" "] * (2 * W + 1) for _ in range(2 * H + 1)]
        for r in range(H):
            g[2 * r + 1][0] = g[2 * r + 1][2 * W] = "|"
            for c in range(W):
                g[2 * r + 1][2 * c + 1] = cell(r, c)
                if c + 1 < W and (r, c, 3) in self.walls:
                    g[2 * r + 1][2 * c + 2] = "|"
                if r + 1 < H and (r, c, 1) in self.walls:
                    g[2 * r + 2][2 * c + 1] = "-"
        for c in range(W):
            g[0][2 * c + 1] = g[2 * H][2 * c + 1] = "-"
        # corners: "+" where a wall segment meets them, as the maps are drawn
        for i in range(0, 2 * H + 1, 2):
            for j in range(0, 2 * W + 1, 2):
                near = [(i - 1, j, "|"), (i + 1, j, "|"), (i, j - 1, "-"), (i, j + 1, "-")]
                if any(0 <= a <= 2 * H and 0 <= b <= 2 * W and g[a][b] == ch for a, b, ch in near):
                    g[i][j] = "+"
        return "\n".join("".join(row) for row in g)


def _lines(drawing: str) -> list[str]:
    lines = [line.rstrip() for line in textwrap.dedent(drawing).strip("\n").splitlines()]
    if not lines or not lines[0]:
        raise ValueError("empty map drawing")
    return lines


def _wall(ch: str, wall: str, where) -> bool:
    if ch == wall:
        return True
    if ch == " ":
        return False
    raise ValueError(f"expected {wall!r} or ' ' for the {where[2]} wall next to cell {where[:2]}, got {ch!r}")


class GridDynamics:
    """Lookup tables of one map and task, and the vectorised transition over them.

    Shared by :class:`GridEnv` (batched) and the gymnasium env (one agent) so both run the
    same dynamics code. All tensors live on ``device``.

    Example:
        >>> import torch
        >>> from torchrl_automaton.envs import make_env
        >>> dyn = make_env("dungeon_quest", role="teacher").dynamics
        >>> out = dyn.transition(dyn.start.view(1), torch.zeros(1, dtype=torch.long),
        ...                      torch.zeros(1, dtype=torch.long), torch.tensor([3]))
        >>> out.position.tolist(), out.label.tolist()
        ([1], [0])
    """

    def __init__(self, layout: GridLayout, task: TaskTable, time_limit: int, device: torch.device | str = "cpu"):
        unknown = sorted(set(layout.symbols.values()) - set(task.alphabet))
        if unknown:
            raise ValueError(f"map symbols {unknown} are not in the task alphabet {task.alphabet}")
        self.layout, self.task, self.time_limit = layout, task, int(time_limit)
        H, W = layout.height, layout.width
        sym_index = {name: i for i, name in enumerate(task.alphabet)}
        nxt = torch.empty(H * W, 4, dtype=torch.long)
        lab = torch.zeros(H * W, 4, dtype=torch.long)
        for r in range(H):
            for c in range(W):
                for a in range(4):
                    rr, cc = layout.move(r, c, a)
                    nxt[r * W + c, a] = rr * W + cc
                    if (rr, cc) != (r, c):
                        lab[r * W + c, a] = sym_index.get(layout.symbols.get((rr, cc)), 0)
        rows = torch.arange(H * W) // W
        cols = torch.arange(H * W) % W
        self.device = torch.device(device)
        self.next_cell = nxt.to(self.device)  # [C, 4]
        self.move_label = lab.to(self.device)  # [C, 4]
        self.cell_rowcol = torch.stack([rows, cols], -1).to(self.device)  # [C, 2]
        # one-hot(row) ⊕ one-hot(col): an MLP separates cells with one linear layer of it.
        obs = torch.cat([torch.nn.functional.one_hot(rows, H), torch.nn.functional.one_hot(cols, W)], -1)
        self.obs_table = obs.float().to(self.device)  # [C, H + W]
        self.free = torch.ones(H * W, dtype=torch.bool)
        for r, c in layout.blocked:
            self.free[r * W + c] = False
        self.free = self.free.to(self.device)
        self.start = torch.tensor(layout.start[0] * W + layout.start[1], device=self.device)
        # random starts only on unlabelled reachable cells, so a reset never emits an event
        starts = sorted(r * W + c for r, c in layout.reachable() if (r, c) not in layout.symbols)
        self.start_cells = torch.tensor(starts, dtype=torch.long, device=self.device)
        self._flat_next = self.next_cell.flatten()
        self._flat_label = self.move_label.flatten()
        self._sigma = len(task.alphabet)
        self._task_next = task.next_state.flatten().to(self.device)
        self._task_success = task.success.to(self.device)
        self._task_terminal = (task.success | task.failure).to(self.device)
        self.task_flags = task.flags.to(self.device)

    @property
    def num_cells(self) -> int:
        return self.layout.num_cells

    def observe(self, position: torch.Tensor) -> torch.Tensor:
        """Float ``[..., H + W]`` observation features of cells ``[...]``."""
        return self.obs_table.index_select(0, position.reshape(-1)).view(*position.shape, -1)

    def flags_of(self, task_state: torch.Tensor) -> torch.Tensor:
        """Bool ``[..., k]`` progress bits of task states ``[...]``."""
        return self.task_flags.index_select(0, task_state.reshape(-1)).view(*task_state.shape, -1)

    def transition(
        self, position: torch.Tensor, task_state: torch.Tensor, elapsed: torch.Tensor, action: torch.Tensor
    ) -> "GridStep":
        """One step for every element of the (equally shaped) long tensors."""
        # index_select on flat tables: several times cheaper than advanced indexing per call
        shape = position.shape
        idx = (position * 4 + action).reshape(-1)
        new_pos = self._flat_next.index_select(0, idx)
        label = self._flat_label.index_select(0, idx)
        new_task = self._task_next.index_select(0, task_state.reshape(-1) * self._sigma + label)
        success = self._task_success.index_select(0, new_task).view(shape)
        terminated = self._task_terminal.index_select(0, new_task).view(shape)
        new_pos, label, new_task = new_pos.view(shape), label.view(shape), new_task.view(shape)
        elapsed = elapsed + 1
        truncated = (elapsed >= self.time_limit) & ~terminated
        return GridStep(new_pos, label, new_task, elapsed, success, terminated, truncated)


@dataclass(frozen=True)
class GridStep:
    """Result of :meth:`GridDynamics.transition` (all tensors, the input's shape).

    Example:
        >>> import torch
        >>> from torchrl_automaton.envs import make_env
        >>> dyn = make_env("officeworld").dynamics
        >>> z = torch.zeros(2, dtype=torch.long)
        >>> step = dyn.transition(dyn.start.expand(2), z, z, torch.tensor([0, 3]))
        >>> step.terminated.tolist(), step.elapsed.tolist()
        ([False, False], [1, 1])
    """

    position: torch.Tensor
    label: torch.Tensor
    task_state: torch.Tensor
    elapsed: torch.Tensor
    success: torch.Tensor
    terminated: torch.Tensor
    truncated: torch.Tensor


class TaskTableEnv(LabelledEnvBase):
    """What :class:`GridEnv` and the continuous env share: a ``dynamics`` object whose task
    table gives ``success``, ``task_flags`` and ``task_state``, and the ground-truth DFA.

    A subclass sets ``self.dynamics`` (with ``task``, ``time_limit``, ``task_flags``,
    ``observe`` and ``flags_of``) and ``self._dfa`` before :meth:`_init_task_env`.
    """

    @property
    def alphabet(self) -> tuple[str, ...]:
        """Event names; index 0 is ``"none"``."""
        return self.dynamics.task.alphabet

    @property
    def time_limit(self) -> int:
        """Steps after which an episode is truncated."""
        return self.dynamics.time_limit

    @property
    def task_flag_names(self) -> tuple[str, ...]:
        """What each column of ``task_flags`` means."""
        return self.dynamics.task.flag_names

    def task_dfa(self) -> DFA:
        """The ground-truth task automaton over :attr:`alphabet` (written by hand per domain)."""
        return DFA(self._dfa.delta.clone(), self._dfa.accepting.clone(), self._dfa.dead.clone(), self._dfa.alphabet)

    def _init_task_env(self, *, observation: TensorSpec, position: TensorSpec, action: TensorSpec,
                       seed: int | None) -> None:
        B, dyn, dev = self.batch_size, self.dynamics, self.device
        n_flags = dyn.task_flags.shape[1]
        self._init_labelled(
            observation=observation, position=position, action=action, success=True,
            entries={"task_flags": Binary(n=n_flags, shape=(*B, n_flags), dtype=torch.bool, device=dev),
                     "task_state": Categorical(dyn.task.num_states, shape=B, dtype=torch.long, device=dev)},
            state=("task_state",),
            reset={"task_flags": dyn.task_flags[0].expand(*B, n_flags).clone(),
                   "task_state": torch.zeros(B, dtype=torch.long, device=dev)},
            seed=seed)

    def _task_output(self, out: GridStep) -> TensorDictBase:
        """The step's output of a transition: reward 1 on success, which terminates."""
        terminated, truncated, success = (x.unsqueeze(-1) for x in (out.terminated, out.truncated, out.success))
        return self._output(
            observation=self.dynamics.observe(out.position), position=out.position, label=out.label,
            success=success, task_flags=self.dynamics.flags_of(out.task_state), task_state=out.task_state,
            elapsed_steps=out.elapsed, reward=success.to(torch.float32), done=terminated | truncated,
            terminated=terminated, truncated=truncated)


class GridEnv(TaskTableEnv):
    """Batched grid world with a non-Markovian task reward (see the module docstring).

    All state lives in the TensorDict: ``position`` (flat cell), ``task_state`` (row of the
    task table, i.e. the inventory) and ``elapsed_steps``; the env object holds only constant
    tables, so any rows can be reset (``"_reset"``) or stepped independently.

    Keys: ``observation`` float ``[*B, H+W]`` (one-hot row ⊕ one-hot column of the position;
    no inventory, no task progress), ``position`` long ``[*B]``, ``label`` long ``[*B]``,
    ``success`` bool ``[*B, 1]``, ``task_flags`` bool ``[*B, k]``, ``task_state`` and
    ``elapsed_steps`` long ``[*B]``, ``reward`` float ``[*B, 1]``, ``done``/``terminated``/
    ``truncated`` bool ``[*B, 1]``. Action: ``Categorical(4)`` index ``[*B]``, or ``OneHot(4)``
    ``[*B, 4]`` with ``action_one_hot=True``.

    Use :func:`~torchrl_automaton.envs.make_env` to build the paper's maps.

    Example:
        >>> import torch
        >>> from torchrl.envs.utils import check_env_specs
        >>> from torchrl_automaton.envs import make_env
        >>> env = make_env("officeworld", batch_size=[4], seed=0)
        >>> check_env_specs(env)
        >>> td = env.reset()
        >>> td["action"] = torch.tensor([0, 1, 2, 3])
        >>> nxt = env.step(td)["next"]
        >>> nxt["position"].shape, nxt["label"].dtype, env.alphabet[0]
        (torch.Size([4]), torch.int64, 'none')
    """

    def __init__(
        self,
        layout: GridLayout,
        task: TaskTable,
        dfa: DFA,
        *,
        time_limit: int,
        batch_size: int | Sequence[int] = (1,),
        device: torch.device | str = "cpu",
        seed: int | None = None,
        action_one_hot: bool = False,
        random_start: bool = False,
        name: str = "grid",
    ) -> None:
        super().__init__(device=device, batch_size=batch_size)
        check_time_limit(time_limit)
        if tuple(dfa.alphabet) != tuple(task.alphabet):
            raise ValueError(f"the DFA alphabet {dfa.alphabet} differs from the task's {task.alphabet}")
        self.name = name
        self.dynamics = GridDynamics(layout, task, time_limit, self.device)
        self._dfa = dfa
        self.action_one_hot = bool(action_one_hot)
        self.random_start = bool(random_start)
        B, dev = self.batch_size, self.device
        H, W = self.grid_shape
        self._init_task_env(
            observation=Bounded(0.0, 1.0, shape=(*B, H + W), dtype=torch.float32, device=dev),
            position=Categorical(self.dynamics.num_cells, shape=B, dtype=torch.long, device=dev),
            action=(OneHot(4, shape=(*B, 4), dtype=torch.long, device=dev) if self.action_one_hot
                    else Categorical(4, shape=B, dtype=torch.long, device=dev)),
            seed=seed)

    # ------------------------------------------------------------------ public geometry / task
    @property
    def layout(self) -> GridLayout:
        return self.dynamics.layout

    @property
    def grid_shape(self) -> tuple[int, int]:
        """``(H, W)``."""
        return self.layout.height, self.layout.width

    @property
    def num_cells(self) -> int:
        """``H * W``; ``position`` lies in ``[0, num_cells)`` and never on a blocked cell."""
        return self.layout.num_cells

    @property
    def free_cells(self) -> torch.Tensor:
        """Bool ``[num_cells]``: ``False`` on blocked cells."""
        return self.dynamics.free.clone()

    def cell_to_rowcol(self, position: torch.Tensor) -> torch.Tensor:
        """Long ``[..., 2]`` (row, col) of flat cells ``[...]``; row 0 is the map's top line."""
        return self.dynamics.cell_rowcol[torch.as_tensor(position, device=self.device)]

    def rowcol_to_cell(self, rowcol: torch.Tensor) -> torch.Tensor:
        """Inverse of :meth:`cell_to_rowcol`."""
        rowcol = torch.as_tensor(rowcol, device=self.device)
        return rowcol[..., 0] * self.layout.width + rowcol[..., 1]

    def next_position(self, position: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """The true deterministic kernel: next cell of each (cell, action index) pair."""
        return self.dynamics.next_cell[torch.as_tensor(position, device=self.device),
                                       torch.as_tensor(action, device=self.device)]

    def transition_table(self) -> torch.Tensor:
        """Long ``[num_cells, 4]``: ``next_position`` for every pair."""
        return self.dynamics.next_cell.clone()

    def label_table(self) -> torch.Tensor:
        """Long ``[num_cells, 4]``: the label emitted by each (cell, action) move."""
        return self.dynamics.move_label.clone()

    def optimal_episode_length(self) -> int:
        """Fewest steps of a successful episode from the start (BFS over cell × task state)."""
        return _bfs_optimal(self.dynamics, int(self.dynamics.start))

    def optimal_actions(self) -> list[int]:
        """One shortest successful action sequence from the start."""
        return _bfs_optimal(self.dynamics, int(self.dynamics.start), plan=True)

    def render(self, tensordict: TensorDictBase | None = None, index: int = 0, mode: str = "rgb_array"):
        """Draw the map with the agent of batch row ``index`` (at the start if no tensordict).

        ``mode="rgb_array"`` gives a uint8 ``[h, w, 3]`` numpy array, ``mode="text"`` a string.
        """
        from torchrl_automaton.envs.render import render_grid

        agent = None
        if tensordict is not None:
            pos = tensordict.get("position").reshape(-1)[index]
            agent = tuple(self.dynamics.cell_rowcol[pos].tolist())
        return render_grid(self.layout, agent=agent if agent is not None else self.layout.start, mode=mode)

    # ------------------------------------------------------------------ EnvBase
    def _start(self) -> dict[str, torch.Tensor]:
        dyn, B = self.dynamics, self.batch_size
        if self.random_start:
            pick = torch.randint(len(dyn.start_cells), B, generator=self._rng, device=self.device)
            position = dyn.start_cells[pick]
        else:
            position = dyn.start.expand(B).clone()
        return {"position": position, "observation": dyn.observe(position)}

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        self._check_full_step(tensordict)
        action = self._action_index(tensordict.get("action"))
        out = self.dynamics.transition(
            tensordict.get("position"), tensordict.get("task_state"), tensordict.get("elapsed_steps"), action
        )
        return self._task_output(out)

    def _action_index(self, action: torch.Tensor) -> torch.Tensor:
        if not self.action_one_hot:
            return self._index_action(action, 4, " (up, down, left, right)")
        if action.is_floating_point():
            raise TypeError(f"{self.name}: action must be an integer tensor, got dtype {action.dtype}")
        if action.shape != (*self.batch_size, 4):
            raise ValueError(f"{self.name}: one-hot action must have shape {(*self.batch_size, 4)}, "
                             f"got {tuple(action.shape)}")
        return action.long().argmax(-1)


def _bfs_optimal(dyn: GridDynamics, start: int, plan: bool = False):
    """BFS over (cell, task state) from (start, 0) to the first success state."""
    nxt = dyn.next_cell.cpu().tolist()
    lab = dyn.move_label.cpu().tolist()
    task_next = dyn.task.next_state.tolist()
    success, failure = dyn.task.success.tolist(), dyn.task.failure.tolist()
    root = (start, 0)
    parent: dict[tuple[int, int], tuple[tuple[int, int], int] | None] = {root: None}
    queue = deque([root])
    while queue:
        cell, q = node = queue.popleft()
        for a in range(4):
            child = (nxt[cell][a], task_next[q][lab[cell][a]])
            if child in parent:
                continue
            parent[child] = (node, a)
            if success[child[1]]:
                actions = []
                while parent[child] is not None:
                    child, act = parent[child]
                    actions.append(act)
                return actions[::-1] if plan else len(actions)
            if not failure[child[1]]:
                queue.append(child)
    raise ValueError("the task cannot be completed from the start")
