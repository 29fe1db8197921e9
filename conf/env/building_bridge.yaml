# building_bridge: 20×20 student, 8×8 teacher map
defaults:
  - /reward@_global_.reward: grid   # the product reward's coefficients (conf/reward/; reward=NAME)
  - _self_
name: building_bridge
# where the surrogate teacher's data comes from: student_abstracted (student data through φ_s)
# or teacher_env (the small teacher map)
surrogate_source: teacher_env
teacher_lr: 0.5           # its α: the teacher map is deterministic
frames:                   # student env frames per algo
  qlearning: 150000
  dqn: 600000            # was 200k; at 600k seed 0 (undistilled) first succeeded at 480k, stable from 540k (docs/RESULTS.md)
  ddpg: 100000
  td3: 100000
