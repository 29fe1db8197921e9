"""Offline trajectory collection and storage (DESIGN "The pipeline": student env → dataset D).

:func:`collect` / :func:`collect_dataset` run a batched env with a behaviour policy (uniform
random mixed with an explorer, :class:`BehaviourConfig`: the built-in domains' subgoal
explorer, or the count-based :class:`NoveltyExplorer` for any env with a discrete ``position``)
or with a policy of your own, and return an
:class:`OfflineDataset`: per-step positions, actions and labels plus each episode's end,
memory-mapped on disk and loadable without the env. :meth:`OfflineDataset.traces` turns it into
RPNI samples. See ``docs/surrogate.md``.

Example:
    >>> from torchrl_automaton.data import collect_dataset
    >>> data = collect_dataset("dungeon_quest", num_episodes=50, batch_size=50, seed=0)
    >>> data.summary().episodes, data.steps["position"].dtype
    (50, torch.int64)
"""

from torchrl_automaton.data.collect import DEFAULT_NUM_EPISODES, EXPLORERS, collect, collect_dataset
from torchrl_automaton.data.dataset import FORMAT, FORMAT_VERSION, DatasetSummary, OfflineDataset, env_signature
from torchrl_automaton.data.novelty import NoveltyExplorer
from torchrl_automaton.data.policies import (
    BehaviourConfig,
    ContinuousSubgoalExplorer,
    GridSubgoalExplorer,
    UniformPolicy,
    subgoal_explorer,
)

__all__ = [
    "DEFAULT_NUM_EPISODES",
    "EXPLORERS",
    "FORMAT",
    "FORMAT_VERSION",
    "BehaviourConfig",
    "ContinuousSubgoalExplorer",
    "DatasetSummary",
    "GridSubgoalExplorer",
    "NoveltyExplorer",
    "OfflineDataset",
    "UniformPolicy",
    "collect",
    "collect_dataset",
    "env_signature",
    "subgoal_explorer",
]
