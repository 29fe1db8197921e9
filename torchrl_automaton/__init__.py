"""torchrl-automaton: non-Markovian RL with learned task automata on TorchRL.

Public names are imported lazily, so ``import torchrl_automaton.automata`` stays free of
torchrl (the automata layer is a plain torch library). Importing the package registers the
gymnasium ids ``torchrl_automaton/<Name>[Teacher]-v0`` by entry-point string (torchrl is
imported only when ``gymnasium.make`` builds one), so gymnasium's
``gymnasium.make("torchrl_automaton:torchrl_automaton/OfficeWorld-v0")`` finds them.
"""

from importlib import import_module

from torchrl_automaton.domains import register_gym_envs

__version__ = "0.1.0"

_EXPORTS = {
    "DFA": "torchrl_automaton.automata",
    "Output": "torchrl_automaton.automata",
    "rpni": "torchrl_automaton.automata",
    "EpisodeEnd": "torchrl_automaton.automata",
    "episode_traces": "torchrl_automaton.automata",
    "make_env": "torchrl_automaton.envs",
    "register_env": "torchrl_automaton.envs",
    "ENV_NAMES": "torchrl_automaton.envs",
    "LabelledEnv": "torchrl_automaton.labelled_env",
    "LabelledEnvBase": "torchrl_automaton.labelled_env",
    "check_env_protocol": "torchrl_automaton.labelled_env",
    "AutomatonTransform": "torchrl_automaton.transforms",
    "LabelingTransform": "torchrl_automaton.transforms",
    "potential": "torchrl_automaton.transforms",
    "PotentialAdvice": "torchrl_automaton.transforms",
    "ProductReward": "torchrl_automaton.transforms",
    "OfflineDataset": "torchrl_automaton.data",
    "collect_dataset": "torchrl_automaton.data",
    "BehaviourConfig": "torchrl_automaton.data",
    "SurrogateEnv": "torchrl_automaton.surrogate",
    "TransitionModel": "torchrl_automaton.surrogate",
    "build_surrogate": "torchrl_automaton.pipeline",
    "AutomatonQ": "torchrl_automaton.objectives",
    "DistillationEstimator": "torchrl_automaton.objectives",
    "DistillationDQNLoss": "torchrl_automaton.objectives",
    "DistillationDDPGLoss": "torchrl_automaton.objectives",
    "DistillationTD3Loss": "torchrl_automaton.objectives",
    "init_table_from_automaton_q": "torchrl_automaton.objectives",
    "fit_actor_prior": "torchrl_automaton.objectives",
    "fit_critic_prior": "torchrl_automaton.objectives",
    "fit_q_prior": "torchrl_automaton.objectives",
    "teacher_state_values": "torchrl_automaton.objectives",
    "lift_teacher_table": "torchrl_automaton.objectives",
    "value_iteration": "torchrl_automaton.objectives",
    "TrainConfig": "torchrl_automaton.trainers",
    "TrainResult": "torchrl_automaton.trainers",
    "TeacherFile": "torchrl_automaton.trainers",
    "train": "torchrl_automaton.trainers",
    "evaluate": "torchrl_automaton.trainers",
    "build_agent": "torchrl_automaton.trainers",
    "make_agent_env": "torchrl_automaton.trainers",
    "counterfactual_transitions": "torchrl_automaton.trainers",
}

__all__ = sorted(_EXPORTS)

register_gym_envs()


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name]), name)
    raise AttributeError(f"module 'torchrl_automaton' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)
