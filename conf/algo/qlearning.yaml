# Tabular Q-learning over (position, ω): DQNLoss's targets, the table written with step α = lr.
defaults:
  - qlearning_schema   # its config node: qlearning's fields only (trainers/algorithms/qlearning.py)
  - _self_
algo: qlearning
total_frames: ${env.frames.qlearning}
target_update: none
replay: false
batch_size: 64            # one table update per collected batch (= frames_per_batch); 1: online Q-learning
lr: 0.5
gamma: 0.99
frames_per_batch: 64
num_envs: 16
eps_init: 1.0
eps_end: 0.1
eps_frames: ${fraction:${.total_frames},0.5}
eval_every: ${fraction:${.total_frames},0.1}
eval_episodes: 16
