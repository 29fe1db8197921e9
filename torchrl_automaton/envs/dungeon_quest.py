"""Dungeon Quest (paper §5, Fig. 1): key → chest (gives the sword); shield; then the dragon.

Events: ``none, key, chest, shield, dragon``. Entering the key cell gives the key; entering the
chest with the key gives the sword (without the key the ``chest`` event still fires and does
nothing); entering the shield cell gives the shield. Entering the dragon ends the episode:
with sword and shield the task is complete (+1), otherwise the hero dies (failure). Items stay
on the map, so re-entering a cell fires its event again (it changes nothing).

Map legend: ``@`` start, ``#`` obstacle, ``K`` key, ``C`` chest, ``S`` shield, ``D`` dragon.
"""

from __future__ import annotations

from torchrl_automaton.automata import DFA
from torchrl_automaton.domains import check_role
from torchrl_automaton.envs.grid import GridEnv, GridLayout
from torchrl_automaton.envs.task import Outcome, TaskTable

__all__ = ["ALPHABET", "STUDENT_MAP", "TEACHER_MAP", "TIME_LIMITS", "layout", "make", "task_dfa", "task_table"]

ALPHABET = ("none", "key", "chest", "shield", "dragon")
LEGEND = {"K": "key", "C": "chest", "S": "shield", "D": "dragon"}

# 10×10, 25 obstacles: the key and the dragon in far corners, the chest behind a wall.
STUDENT_MAP = """
    @...#....K
    .##.#.##..
    .#......#.
    ...##.....
    ##...#.#.#
    S..#......
    ...#.C#...
    .#...##.#.
    .#.#......
    .......#.D
"""

# 5×5, 2 obstacles: the same task with short distances.
TEACHER_MAP = """
    @...K
    .#...
    S..C.
    ..#..
    ....D
"""

#: default truncation, 3.5× the optimal episode length (42 and 14 steps)
TIME_LIMITS = {"student": 150, "teacher": 50}


def _rule(inventory: tuple[bool, bool, bool], event: str) -> tuple[tuple[bool, bool, bool], Outcome]:
    key, sword, shield = inventory
    if event == "key":
        key = True
    elif event == "chest":
        sword = sword or key
    elif event == "shield":
        shield = True
    elif event == "dragon":
        return inventory, Outcome.SUCCESS if (sword and shield) else Outcome.FAILURE
    return (key, sword, shield), Outcome.RUNNING


def task_table() -> TaskTable:
    """The task as the env runs it (inventory ``(key, sword, shield)``).

    Example:
        >>> from torchrl_automaton.envs.dungeon_quest import task_table
        >>> task_table().flag_names
        ('key', 'sword', 'shield')
    """
    return TaskTable.from_rule(ALPHABET, (False, False, False), _rule, flags=lambda inv: inv,
                               flag_names=("key", "sword", "shield"))


def task_dfa() -> DFA:
    """Ground-truth automaton, 8 states, written by hand (canonical numbering).

    0 start, 1 key, 2 shield, 3 dead (dragon too early), 4 key+sword, 5 key+shield,
    6 sword+shield, 7 accept.

    Example:
        >>> from torchrl_automaton.envs.dungeon_quest import task_dfa
        >>> dfa = task_dfa()            # key, chest, shield, dragon  /  dragon first
        >>> dfa.accepts([[1, 2, 3, 4], [4]]).tolist(), dfa.num_states
        ([True, False], 8)
    """
    #        none key chest shield dragon
    delta = [[0, 1, 0, 2, 3],
             [1, 1, 4, 5, 3],
             [2, 5, 2, 2, 3],
             [3, 3, 3, 3, 3],
             [4, 4, 4, 6, 3],
             [5, 5, 6, 5, 3],
             [6, 6, 6, 6, 7],
             [7, 7, 7, 7, 7]]
    accepting = [q == 7 for q in range(8)]
    dead = [q == 3 for q in range(8)]
    return DFA(delta, accepting, dead, ALPHABET)


def layout(role: str = "student") -> GridLayout:
    """The student (10×10) or teacher (5×5) map.

    Example:
        >>> from torchrl_automaton.envs.dungeon_quest import layout
        >>> layout("teacher").symbols[(4, 4)]
        'dragon'
    """
    return GridLayout.from_ascii(STUDENT_MAP if check_role(role) == "student" else TEACHER_MAP, LEGEND)


def make(role: str = "student", *, time_limit: int | None = None, **kwargs) -> GridEnv:
    """Build the env; ``kwargs`` go to :class:`~torchrl_automaton.envs.grid.GridEnv`.

    Example:
        >>> from torchrl_automaton.envs import dungeon_quest
        >>> env = dungeon_quest.make("teacher", batch_size=[2])
        >>> env.grid_shape, env.optimal_episode_length()
        ((5, 5), 14)
    """
    role = check_role(role)
    return GridEnv(layout(role), task_table(), task_dfa(),
                   time_limit=TIME_LIMITS[role] if time_limit is None else time_limit,
                   name=f"dungeon_quest/{role}", **kwargs)
