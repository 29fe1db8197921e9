# officeworld: 9×12 student (the reward_machines map), 6×9 teacher map
defaults:
  - /reward@_global_.reward: grid   # the product reward's coefficients (conf/reward/; reward=NAME)
  - _self_
name: officeworld
# where the surrogate teacher's data comes from: student_abstracted (student data through φ_s)
# or teacher_env (the small teacher map)
surrogate_source: teacher_env
teacher_lr: 0.5           # its α: the teacher map is deterministic
frames:                   # student env frames per algo
  qlearning: 60000
  dqn: 600000
  ddpg: 100000
  td3: 100000
