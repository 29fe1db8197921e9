# officeworld: 9×12 student (the reward_machines map), 6×9 teacher map
defaults:
  - /reward@_global_.reward: grid   # the product reward's coefficients (conf/reward/; reward=NAME)
  - _self_
name: officeworld
# The surrogate (paper §4.2): transfer=paper reads the small teacher map, which has no φ_s;
# the state-level transfers (lifted, advice) read the student's own observed states, Ŝ ⊆ S
# (φ_s the identity: factor 1), so the planned teacher is optimal in the data's own model
surrogate_source: ${per_transfer:${transfer},teacher_env,student_abstracted}
factor: ${per_transfer:${transfer},2,1}
teacher_lr: 0.5           # its α: the teacher map is deterministic
eval_random_starts: 16    # each student evaluation adds 16 greedy episodes from random unlabelled starts (ω initial): random_start_success_rate
frames:                   # student env frames per algo
  qlearning: 60000
  dqn: 600000
  ddpg: 100000
  td3: 100000
