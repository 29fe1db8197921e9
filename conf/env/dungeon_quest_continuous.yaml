# dungeon_quest_continuous: 10.0×10.0 plane; the surrogate discretizes it on grid_shape
defaults:
  - /reward@_global_.reward: continuous   # the product reward's coefficients (conf/reward/; reward=NAME)
  - _self_
name: dungeon_quest_continuous
random_start: true       # training rows start anywhere (evaluation always from the map's start)
# where the surrogate teacher's data comes from: student_abstracted (student data through φ_s)
# or teacher_env (the small teacher map)
surrogate_source: student_abstracted
teacher_frames: 100000    # tabular teacher in surrogate ⊗ DFA
teacher_lr: 0.1           # α 0.5 left the teacher at 1–85% of an optimal 100% in this noisy surrogate (docs/training.md)
eval_random_starts: 16    # each student evaluation adds 16 greedy episodes from random unlabelled starts (ω initial): random_start_success_rate
frames:                   # student env frames per algo
  qlearning: 60000
  dqn: 100000
  ddpg: 150000
  td3: 150000
