"""OfficeWorld (Toro Icarte et al., reward machines; paper Appendix A.2): coffee → mail → office.

Events: ``none, coffee, mail, office, plant, a, b, c, d``. The task: get coffee, then the mail
(mail before coffee fires ``mail`` and does nothing), then enter the office holding both
(+1); entering a plant at any time fails the episode. The corner markers ``a``–``d`` are events
too, ignored by this task.

Student map: the reward machines map, 12 wide × 9 tall, drawn in the walled format of
:meth:`~torchrl_automaton.envs.grid.GridLayout.from_walled_ascii`. Its coordinates are
``(x, y)`` with ``y = 0`` at the *bottom*, as in the reward machines code: the top line of the
drawing is ``y = 8``, so cell ``(x, y)`` is ``(row, col) = (8 − y, x)`` and ``position =
(8 − y) * 12 + x``; action ``up`` increases ``y``. Legend (the reward machines letters):
``a b c d`` corner markers, ``e`` mail, ``f`` coffee, ``g`` office, ``n`` plant, ``@`` start
(2, 1).

Teacher map: 6 rows × 9 columns, open plan with 6 obstacles (``#``), one coffee, and two plants.
"""

from __future__ import annotations

from torchrl_automaton.automata import DFA
from torchrl_automaton.domains import check_role
from torchrl_automaton.envs.grid import GridEnv, GridLayout
from torchrl_automaton.envs.task import Outcome, TaskTable

__all__ = ["ALPHABET", "STUDENT_MAP", "TEACHER_MAP", "TIME_LIMITS", "layout", "make", "task_dfa", "task_table",
           "xy_to_cell"]

ALPHABET = ("none", "coffee", "mail", "office", "plant", "a", "b", "c", "d")
LEGEND = {"f": "coffee", "e": "mail", "g": "office", "n": "plant", "a": "a", "b": "b", "c": "c", "d": "d"}

# Rooms are 3×3; doors are gaps in the walls. Top line is y = 8, left column x = 0.
STUDENT_MAP = """
    +-+-+-+-+-+-+-+-+-+-+-+-+
    |. . .|. . .|. . .|. . .|
    +     +     +     +     +
    |. b . . n . . n . . c .|
    +     +     +     +     +
    |. . .|f . .|. . .|. . .|
    +-+ +-+-+ +-+-+ +-+-+ +-+
    |. . .|. . .|. . .|. . .|
    +     +     +     +     +
    |. n .|. g .|. e .|. n .|
    +     +     +     +     +
    |. . .|. . .|. . .|. . .|
    +-+ +-+-+-+-+-+-+-+-+ +-+
    |. . .|. . .|. . f|. . .|
    +     +     +     +     +
    |. a @ . n . . n . . d .|
    +     +     +     +     +
    |. . .|. . .|. . .|. . .|
    +-+-+-+-+-+-+-+-+-+-+-+-+
"""

TEACHER_MAP = """
    b...#...c
    ..f.#.n..
    .........
    ##..g..##
    ..@...e..
    a..n....d
"""

#: default truncation, about 4× the optimal episode length (29 and 13 steps)
TIME_LIMITS = {"student": 120, "teacher": 50}


def xy_to_cell(x: int, y: int) -> int:
    """Flat ``position`` of reward-machines coordinates ``(x, y)`` on the student map.

    Example:
        >>> from torchrl_automaton.envs.officeworld import xy_to_cell
        >>> xy_to_cell(2, 1)  # the start: row 8 - 1 = 7, column 2
        86
    """
    if not (0 <= x < 12 and 0 <= y < 9):
        raise ValueError(f"(x, y) must lie in [0, 12) × [0, 9), got ({x}, {y})")
    return (8 - y) * 12 + x


def _rule(inventory: tuple[bool, bool], event: str) -> tuple[tuple[bool, bool], Outcome]:
    coffee, mail = inventory
    if event == "plant":
        return inventory, Outcome.FAILURE
    if event == "coffee":
        return (True, mail), Outcome.RUNNING
    if event == "mail":
        return (coffee, mail or coffee), Outcome.RUNNING
    if event == "office" and mail:
        return inventory, Outcome.SUCCESS
    return inventory, Outcome.RUNNING


def task_table() -> TaskTable:
    """The task as the env runs it (inventory ``(coffee, mail)``).

    Example:
        >>> from torchrl_automaton.envs.officeworld import task_table
        >>> task_table().flag_names
        ('coffee', 'mail')
    """
    return TaskTable.from_rule(ALPHABET, (False, False), _rule, flags=lambda inv: inv,
                               flag_names=("coffee", "mail"))


def task_dfa() -> DFA:
    """Ground-truth automaton, 5 states, written by hand: 0 start, 1 coffee, 2 dead (plant),
    3 coffee+mail, 4 accept.

    Example:
        >>> from torchrl_automaton.envs.officeworld import task_dfa
        >>> coffee, mail, office, plant = 1, 2, 3, 4
        >>> task_dfa().output([[coffee, mail, office], [mail, coffee, office], [coffee, plant]]).tolist()
        [1, 0, 2]
    """
    #        none coffee mail office plant a  b  c  d
    delta = [[0, 1, 0, 0, 2, 0, 0, 0, 0],
             [1, 1, 3, 1, 2, 1, 1, 1, 1],
             [2, 2, 2, 2, 2, 2, 2, 2, 2],
             [3, 3, 3, 4, 2, 3, 3, 3, 3],
             [4, 4, 4, 4, 4, 4, 4, 4, 4]]
    return DFA(delta, [q == 4 for q in range(5)], [q == 2 for q in range(5)], ALPHABET)


def layout(role: str = "student") -> GridLayout:
    """The student (9 rows × 12 columns, walled) or teacher (6 × 9) map.

    Example:
        >>> from torchrl_automaton.envs.officeworld import layout, xy_to_cell
        >>> student = layout("student")
        >>> divmod(xy_to_cell(4, 4), 12), student.symbols[divmod(xy_to_cell(4, 4), 12)]
        ((4, 4), 'office')
    """
    if check_role(role) == "student":
        return GridLayout.from_walled_ascii(STUDENT_MAP, LEGEND)
    return GridLayout.from_ascii(TEACHER_MAP, LEGEND)


def make(role: str = "student", *, time_limit: int | None = None, **kwargs) -> GridEnv:
    """Build the env; ``kwargs`` go to :class:`~torchrl_automaton.envs.grid.GridEnv`.

    Example:
        >>> from torchrl_automaton.envs import officeworld
        >>> env = officeworld.make()
        >>> env.grid_shape, env.num_cells, int(env.dynamics.start) == officeworld.xy_to_cell(2, 1)
        ((9, 12), 108, True)
    """
    role = check_role(role)
    return GridEnv(layout(role), task_table(), task_dfa(),
                   time_limit=TIME_LIMITS[role] if time_limit is None else time_limit,
                   name=f"officeworld/{role}", **kwargs)
