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
offline_episodes: all     # the dataset's episodes it draws from: all | successful (DQfD's demonstrations)
pretrain_updates: 0       # gradient steps on offline batches alone before the first frame (DQfD's pre-training)
demo_margin: 0.0          # DQfD's large-margin loss on the offline rows: its margin l (0: off; DQfD's 0.8)
demo_weight: 1.0          # ... and its weight λ
lr: 5.0e-4
adam_eps: 1.0e-8            # Adam's ε (torch's default)
prior_steps: 20000        # Adam steps fitting the network to the teacher's lifted table (3,000 left Dungeon Quest and Building Bridge at 0% before any update; docs/RESULTS.md)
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
