"""Pure automata, no RL: the three-output :class:`DFA`, its learners :func:`rpni`, :func:`edsm` and
:func:`sat_dfa` (the smallest consistent DFA), and trace extraction."""

from torchrl_automaton.automata.dfa import DFA, MAX_TRANSITIONS, Output
from torchrl_automaton.automata.edsm import edsm
from torchrl_automaton.automata.rpni import PrefixTree, rpni
from torchrl_automaton.automata.sat import sat_dfa
from torchrl_automaton.automata.traces import EpisodeEnd, episode_traces

__all__ = ["DFA", "MAX_TRANSITIONS", "Output", "rpni", "edsm", "sat_dfa", "PrefixTree", "EpisodeEnd", "episode_traces"]
