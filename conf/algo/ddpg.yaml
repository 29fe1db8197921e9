# DDPG: tanh actor, one critic over observation ⊕ one-hot ω (⊕ action).
algo: ddpg
total_frames: ${env.frames.ddpg}
target_update: soft
tau: 0.005
replay: true
buffer_size: 200000
batch_size: 128
utd: 8
lr: 1.0e-3
gamma: 0.99
hidden: [128, 128]
frames_per_batch: 64
num_envs: 16
init_random_frames: 5000
noise_sigma_init: 0.5
noise_sigma_end: 0.1
noise_frames: ${fraction:${.total_frames},0.5}
eval_every: ${fraction:${.total_frames},0.1}
eval_episodes: 16
