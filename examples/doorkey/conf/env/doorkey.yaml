# doorkey: MiniGrid DoorKey 5×5, one layout (examples/doorkey/doorkey_env.py), through the env protocol.
# PYTHONPATH=examples/doorkey python experiments/train.py --config-dir examples/doorkey/conf env=doorkey algo=qlearning
defaults:
  - /reward@_global_.reward: grid   # the product reward's coefficients (conf/reward/)
  - _self_
name: doorkey
factory: doorkey_env:make # the module must be importable: PYTHONPATH=examples/doorkey
# MiniGrid's max_steps. Its default, 10·5² = 250 (the factory's), makes the collection's unsuccessful
# episodes 2.5× longer; the optimal episode is 11 steps.
time_limit: 100
# DoorKey has no teacher map: the surrogate counts the student's own transitions. Its φ_s is the
# identity on `position` (cell × direction × key/door stage, 400 indices; a user env without an
# abstractions() method), so env.factor and env.grid_shape do not apply.
surrogate_source: student_abstracted
teacher_frames: 20480     # the teacher's frames in surrogate ⊗ DFA (planned: its ε-greedy experience for AutomatonQ)
teacher_lr: 0.5           # its α: MiniGrid is deterministic
frames:                   # student env frames per algo: only a tabular student (a network prior needs the
  qlearning: 20480        # built-in envs' observation tables)
