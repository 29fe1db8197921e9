"""Minecraft Building Bridge (paper Appendix A.3): wood and iron, in any order, then the factory.

Events: ``none, wood, iron, factory``. Entering a wood (iron) source gives wood (iron);
entering the factory holding both completes the task, earlier it fires ``factory`` and does
nothing. There is no failure.

Map legend: ``@`` start, ``#`` obstacle, ``W`` wood, ``I`` iron, ``F`` factory.
"""

from __future__ import annotations

from torchrl_automaton.automata import DFA
from torchrl_automaton.domains import check_role
from torchrl_automaton.envs.grid import GridEnv, GridLayout
from torchrl_automaton.envs.task import Outcome, TaskTable

__all__ = ["ALPHABET", "STUDENT_MAP", "TEACHER_MAP", "TIME_LIMITS", "layout", "make", "task_dfa", "task_table"]

ALPHABET = ("none", "wood", "iron", "factory")
LEGEND = {"W": "wood", "I": "iron", "F": "factory"}

# 20×20, 20 obstacles; wood and iron on opposite sides, the factory far from the start.
STUDENT_MAP = """
    @.......#...........
    ....................
    ..#.........#.......
    ......#.............
    ..........#.........
    .W..................
    ....#.......#.......
    ........#...........
    ..#.............#..I
    ......#....#........
    ....................
    .#..................
    ........#...........
    ...#................
    ...........#........
    ......#.............
    ..#.................
    ............#....F..
    ........#...........
    ....................
"""

# 8×8, 8 obstacles.
TEACHER_MAP = """
    @...#...
    .#......
    ....#.I.
    .W......
    ..#..#..
    ......#.
    .#......
    ....#.F.
"""

#: default truncation, about 4× the optimal episode length (38 and 17 steps)
TIME_LIMITS = {"student": 150, "teacher": 60}


def _rule(inventory: tuple[bool, bool], event: str) -> tuple[tuple[bool, bool], Outcome]:
    wood, iron = inventory
    if event == "wood":
        return (True, iron), Outcome.RUNNING
    if event == "iron":
        return (wood, True), Outcome.RUNNING
    if event == "factory" and wood and iron:
        return inventory, Outcome.SUCCESS
    return inventory, Outcome.RUNNING


def task_table() -> TaskTable:
    """The task as the env runs it (inventory ``(wood, iron)``).

    Example:
        >>> from torchrl_automaton.envs.building_bridge import task_table
        >>> task_table().alphabet
        ('none', 'wood', 'iron', 'factory')
    """
    return TaskTable.from_rule(ALPHABET, (False, False), _rule, flags=lambda inv: inv, flag_names=("wood", "iron"))


def task_dfa() -> DFA:
    """Ground-truth automaton, 5 states, written by hand: 0 start, 1 wood, 2 iron, 3 both, 4 accept.

    Example:
        >>> from torchrl_automaton.envs.building_bridge import task_dfa
        >>> task_dfa().accepts([[2, 1, 3], [1, 3]]).tolist()
        [True, False]
    """
    #        none wood iron factory
    delta = [[0, 1, 2, 0],
             [1, 1, 3, 1],
             [2, 3, 2, 2],
             [3, 3, 3, 4],
             [4, 4, 4, 4]]
    return DFA(delta, [q == 4 for q in range(5)], [False] * 5, ALPHABET)


def layout(role: str = "student") -> GridLayout:
    """The student (20×20) or teacher (8×8) map.

    Example:
        >>> from torchrl_automaton.envs.building_bridge import layout
        >>> len(layout("student").blocked), len(layout("teacher").blocked)
        (20, 8)
    """
    return GridLayout.from_ascii(STUDENT_MAP if check_role(role) == "student" else TEACHER_MAP, LEGEND)


def make(role: str = "student", *, time_limit: int | None = None, **kwargs) -> GridEnv:
    """Build the env; ``kwargs`` go to :class:`~torchrl_automaton.envs.grid.GridEnv`.

    Example:
        >>> from torchrl_automaton.envs import building_bridge
        >>> building_bridge.make().grid_shape
        (20, 20)
    """
    role = check_role(role)
    return GridEnv(layout(role), task_table(), task_dfa(),
                   time_limit=TIME_LIMITS[role] if time_limit is None else time_limit,
                   name=f"building_bridge/{role}", **kwargs)
