# python experiments/learn_automaton.py [env=NAME] [seed=N] [dataset.episodes=N] ...
defaults:
  - learn_automaton_schema
  - env: dungeon_quest
  - _self_

seed: 0
dataset:
  episodes: 2000            # student-env episodes for RPNI (and the surrogate when abstracted)
  batch_size: 1024          # env rows collecting in parallel
  explorer_fraction: 0.75   # share of episodes driven by the subgoal explorer (rest: uniform)
  epsilon: 0.3              # random-action rate of explorer episodes
  path: null                # reuse a saved dataset folder instead of collecting
rpni:
  collapse_repeats: false
surrogate:
  source: ${env.surrogate_source}
  episodes: 2000            # teacher-map episodes when source=teacher_env
  alpha: 0.0                # Laplace smoothing of the counts
  support: observed         # all | observed

hydra:
  run:
    dir: outputs/learn_automaton/${env.name}/seed${seed}
  sweep:
    dir: multirun/learn_automaton
    subdir: ${hydra.job.override_dirname}
  job:
    chdir: false
