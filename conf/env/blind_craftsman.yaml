# blind_craftsman: 12×12 student, 6×6 teacher map
defaults:
  - /reward@_global_.reward: grid   # the product reward's coefficients (conf/reward/; reward=NAME)
  - _self_
name: blind_craftsman
# where the surrogate teacher's data comes from: student_abstracted (student data through φ_s)
# or teacher_env (the small teacher map)
surrogate_source: teacher_env
teacher_lr: 0.5           # its α: the teacher map is deterministic
frames:                   # student env frames per algo
  qlearning: 100000
  dqn: 400000            # with γ 0.95 (conf/env_algo/blind_craftsman_dqn.yaml): 2 seeds reached 100% at 210k and 300k of 300k
  ddpg: 100000
  td3: 100000
