# blind_craftsman: 12×12 student, 6×6 teacher map
defaults:
  - /reward@_global_.reward: grid   # the product reward's coefficients (conf/reward/; reward=NAME)
  - _self_
name: blind_craftsman
# The surrogate (paper §4.2): transfer=paper reads the small teacher map, which has no φ_s;
# the state-level transfers (lifted, advice) read the student's own observed states, Ŝ ⊆ S
# (φ_s the identity: factor 1), so the planned teacher is optimal in the data's own model
surrogate_source: ${per_transfer:${transfer},teacher_env,student_abstracted}
factor: ${per_transfer:${transfer},2,1}
teacher_lr: 0.5           # its α: the teacher map is deterministic
eval_random_starts: 16    # each student evaluation adds 16 greedy episodes from random unlabelled starts (ω initial): random_start_success_rate
frames:                   # student env frames per algo
  qlearning: 100000
  dqn: 400000            # with γ 0.95 (conf/env_algo/blind_craftsman_dqn.yaml): 2 seeds reached 100% at 210k and 300k of 300k
  ddpg: 100000
  td3: 100000
