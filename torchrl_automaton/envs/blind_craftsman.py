"""Blind Craftsman (paper Appendix A.1): gather wood, craft three tools, return home.

Events: ``none, wood, factory, home``. Entering a wood source adds one wood to the carried
stock, at most 2 (a third entry fires ``wood`` and adds nothing). Entering the factory turns
every carried wood into a tool (tools count up to 3; wood beyond that is used up too).
Entering home with 3 tools completes the task; earlier it fires ``home`` and does nothing.
There is no failure.

Map legend: ``@`` start, ``#`` obstacle, ``W`` wood source, ``F`` factory, ``H`` home.
"""

from __future__ import annotations

from torchrl_automaton.automata import DFA
from torchrl_automaton.domains import check_role
from torchrl_automaton.envs.grid import GridEnv, GridLayout
from torchrl_automaton.envs.task import Outcome, TaskTable

__all__ = ["ALPHABET", "STUDENT_MAP", "TEACHER_MAP", "TIME_LIMITS", "layout", "make", "task_dfa", "task_table"]

ALPHABET = ("none", "wood", "factory", "home")
LEGEND = {"W": "wood", "F": "factory", "H": "home"}
MAX_WOOD, TOOLS_NEEDED = 2, 3

# 12×12, 15 obstacles, three wood sources; the start is next to home.
STUDENT_MAP = """
    H@...#.....W
    ...#....#...
    .#....#.#...
    ......#.....
    ....#.....#.
    #.......F...
    .........#..
    .W....#.....
    ...#........
    ..........#.
    .#.....W....
    ............
"""

# 6×6, 4 obstacles, two wood sources.
TEACHER_MAP = """
    H@...W
    ..#...
    ..#...
    ...F..
    W...##
    ......
"""

#: default truncation, about 4× the optimal episode length (45 and 25 steps)
TIME_LIMITS = {"student": 200, "teacher": 100}


def _rule(inventory: tuple[int, int], event: str) -> tuple[tuple[int, int], Outcome]:
    wood, tools = inventory
    if event == "wood":
        return (min(wood + 1, MAX_WOOD), tools), Outcome.RUNNING
    if event == "factory":
        return (0, min(tools + wood, TOOLS_NEEDED)), Outcome.RUNNING
    if event == "home" and tools >= TOOLS_NEEDED:
        return inventory, Outcome.SUCCESS
    return inventory, Outcome.RUNNING


def _flags(inventory: tuple[int, int]) -> tuple[bool, ...]:
    wood, tools = inventory
    return (wood >= 1, wood >= 2, tools >= 1, tools >= 2, tools >= 3)


def task_table() -> TaskTable:
    """The task as the env runs it (inventory ``(wood, tools)``, flags thermometer-coded).

    Example:
        >>> from torchrl_automaton.envs.blind_craftsman import task_table
        >>> task_table().flags[0].tolist()  # nothing carried, nothing made
        [False, False, False, False, False]
    """
    return TaskTable.from_rule(ALPHABET, (0, 0), _rule, flags=_flags,
                               flag_names=("wood>=1", "wood>=2", "tools>=1", "tools>=2", "tools>=3"))


def task_dfa() -> DFA:
    """Ground-truth minimal automaton, 8 states, written by hand (canonical numbering).

    0 (wood, tools) = (0, 0), 1 (1, 0), 2 (2, 0), 3 (0, 1); 4 "two units made or carried
    with a tool already made": (0, 2) or (1, 1), which behave the same (one more wood, then
    the factory, or the factory and two more wood); 5 "enough for the third tool"
    (wood + tools ≥ 3, tools < 3: the next factory visit completes the tools whatever the
    split); 6 three tools; 7 accept (home with three tools). (2, 0) differs from 4 because
    the carry limit wastes a third wood.

    Example:
        >>> from torchrl_automaton.envs.blind_craftsman import task_dfa
        >>> w, f, h = 1, 2, 3
        >>> task_dfa().accepts([[w, w, f, w, f, h], [w, w, w, f, h]]).tolist()
        [True, False]
    """
    #        none wood factory home
    delta = [[0, 1, 0, 0],
             [1, 2, 3, 1],
             [2, 2, 4, 2],
             [3, 4, 3, 3],
             [4, 5, 4, 4],
             [5, 5, 6, 5],
             [6, 6, 6, 7],
             [7, 7, 7, 7]]
    return DFA(delta, [q == 7 for q in range(8)], [False] * 8, ALPHABET)


def layout(role: str = "student") -> GridLayout:
    """The student (12×12) or teacher (6×6) map.

    Example:
        >>> from torchrl_automaton.envs.blind_craftsman import layout
        >>> len(layout("student").blocked), layout("teacher").start
        (15, (0, 1))
    """
    return GridLayout.from_ascii(STUDENT_MAP if check_role(role) == "student" else TEACHER_MAP, LEGEND)


def make(role: str = "student", *, time_limit: int | None = None, **kwargs) -> GridEnv:
    """Build the env; ``kwargs`` go to :class:`~torchrl_automaton.envs.grid.GridEnv`.

    Example:
        >>> from torchrl_automaton.envs import blind_craftsman
        >>> env = blind_craftsman.make("teacher")
        >>> env.alphabet, env.grid_shape
        (('none', 'wood', 'factory', 'home'), (6, 6))
    """
    role = check_role(role)
    return GridEnv(layout(role), task_table(), task_dfa(),
                   time_limit=TIME_LIMITS[role] if time_limit is None else time_limit,
                   name=f"blind_craftsman/{role}", **kwargs)
