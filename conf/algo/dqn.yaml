# Double DQN over observation ⊕ one-hot ω, soft target updates, 16 gradient steps per 64 frames.
algo: dqn
total_frames: ${env.frames.dqn}
target_update: soft
tau: 0.005
double_dqn: true
replay: true
buffer_size: 200000
batch_size: 128
utd: 16
lr: 5.0e-4
gamma: 0.99
hidden: [128, 128]
frames_per_batch: 64
num_envs: 16
init_random_frames: 2000
eps_init: 1.0
eps_end: 0.1
eps_frames: ${fraction:${.total_frames},0.75}
eval_every: ${fraction:${.total_frames},0.1}
eval_episodes: 16
