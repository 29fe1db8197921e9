# Double DQN over observation ⊕ one-hot ω, soft target updates, 4 gradient steps per 64 frames.
# OfficeWorld needs ε to stay high (0.3) for the agent to find mail and then the office; with
# eps_end 0.1 it never reached the office in 300k frames.
defaults:
  - dqn_schema   # its config node: dqn's fields only (trainers/algorithms/dqn.py)
  - _self_
algo: dqn
total_frames: ${env.frames.dqn}
target_update: soft
tau: 0.005
double_dqn: true
replay: true
buffer_size: 200000
batch_size: 128
utd: 4
offline_ratio: 0.0        # share of each replay batch drawn from the offline dataset (RLPD's symmetric sampling: 0.5)
lr: 5.0e-4
adam_eps: 1.0e-8            # Adam's ε (torch's default)
gamma: 0.99
hidden: [128, 128]
frames_per_batch: 64
num_envs: 16
init_random_frames: 2000
eps_init: 1.0
eps_end: 0.3
eps_frames: ${fraction:${.total_frames},0.25}
eval_every: ${fraction:${.total_frames},0.05}
eval_episodes: 16
