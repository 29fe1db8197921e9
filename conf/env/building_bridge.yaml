# building_bridge: 20×20 student, 8×8 teacher map
defaults:
  - /reward@_global_.reward: grid   # the product reward's coefficients (conf/reward/; reward=NAME)
  - _self_
name: building_bridge
# The surrogate (paper §4.2): transfer=paper reads the small teacher map, which has no φ_s;
# the state-level transfers (lifted, advice) read the student's own observed states, Ŝ ⊆ S
# (φ_s the identity: factor 1), so the planned teacher is optimal in the data's own model
surrogate_source: ${per_transfer:${transfer},teacher_env,student_abstracted}
factor: ${per_transfer:${transfer},2,1}
teacher_lr: 0.5           # its α: the teacher map is deterministic
eval_random_starts: 16    # each student evaluation adds 16 greedy episodes from random unlabelled starts (ω initial): random_start_success_rate
frames:                   # student env frames per algo
  qlearning: 150000
  dqn: 600000            # was 200k; at 600k seed 0 (undistilled) first succeeded at 480k, stable from 540k (docs/RESULTS.md)
  ddpg: 100000
  td3: 100000
