# TD3: tanh actor, twin critics over observation ⊕ one-hot ω (⊕ action), delayed actor.
defaults:
  - td3_schema   # its config node: td3's fields only (trainers/algorithms/td3.py)
  - _self_
algo: td3
total_frames: ${env.frames.td3}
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
actor_penalty_margin: 1.5  # ... beyond |u| = 1.5 only (tanh 0.91): a weak action is not pulled to a standstill (docs/training.md)
policy_delay: 2
policy_noise: 0.2
noise_clip: 0.5
eval_every: ${fraction:${.total_frames},0.1}
eval_episodes: 16
