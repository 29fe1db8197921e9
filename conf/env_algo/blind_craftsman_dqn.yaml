# @package _global_
# Blind Craftsman with the DQN student (train.yaml picks this file for env=blind_craftsman
# algo=dqn). With γ = 0.99 the network stayed at 0% through 600k frames: a step changes the
# value by ~1%, too little for the fit to resolve on the 12×12 map, and the greedy policy
# alternated between two cells in ω = 0. With γ = 0.95 two seeds reached 100% within 300k
# (docs/RESULTS.md). The step cost stays at 1 − γ, so loitering never pays under shaping.
algo:
  gamma: 0.95
reward:
  step_cost: 0.05
