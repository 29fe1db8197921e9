# DDPG: tanh actor, one critic over observation ⊕ one-hot ω (⊕ action).
defaults:
  - ddpg_schema   # its config node: ddpg's fields only (trainers/algorithms/ddpg.py)
  - _self_
algo: ddpg
total_frames: ${env.frames.ddpg}
target_update: soft
tau: 0.005
replay: true
buffer_size: 200000
batch_size: 256
utd: 16
offline_ratio: 0.0        # share of each replay batch drawn from the offline dataset (RLPD's symmetric sampling: 0.5)
offline_episodes: all     # the dataset's episodes it draws from: all | successful (DQfD's demonstrations)
pretrain_updates: 0       # gradient steps on offline batches alone before the first frame (DQfD's pre-training)
lr: 1.0e-3
gamma: 0.95                # 0.99 leaves the critic ~1% value differences per step to resolve (docs/training.md)
hidden: [128, 128]
frames_per_batch: 64
num_envs: 16
init_random_frames: 5000
noise_sigma_init: 0.5
noise_sigma_end: 0.1
noise_frames: ${fraction:${.total_frames},0.67}
actor_penalty: 0.01        # squared pre-tanh output: keeps the actor out of saturation against walls
eval_every: ${fraction:${.total_frames},0.1}
eval_episodes: 16
