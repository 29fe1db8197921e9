# dungeon_quest: 10×10 student, 5×5 teacher map; the surrogate abstracts the student's data (paper §5)
defaults:
  - /reward@_global_.reward: grid   # the product reward's coefficients (conf/reward/; reward=NAME)
  - _self_
name: dungeon_quest
# where the surrogate teacher's data comes from: student_abstracted (student data through φ_s)
# or teacher_env (the small teacher map)
surrogate_source: student_abstracted
teacher_lr: 0.1           # its α: 0.5 left 7 of 10 teachers at 0% in this coarsened, stochastic surrogate (docs/RESULTS.md)
frames:                   # student env frames per algo
  qlearning: 60000
  dqn: 400000            # at 100k 1 of 6 undistilled seeds succeeded; seed 0 first at 380k (docs/distillation.md)
  ddpg: 100000
  td3: 100000
