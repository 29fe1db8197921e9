# dungeon_quest: 10×10 student, 5×5 teacher map; the surrogate abstracts the student's data (paper §5)
defaults:
  - /reward@_global_.reward: grid   # the product reward's coefficients (conf/reward/; reward=NAME)
  - _self_
name: dungeon_quest
# The surrogate (paper §4.2): transfer=paper reads the student's data through a 2×2 φ_s (the
# paper's 5×5 teacher); the state-level transfers (lifted, advice) read the student's own
# observed states, Ŝ ⊆ S (φ_s the identity: factor 1), so the planned teacher is optimal in the
# data's own model
surrogate_source: student_abstracted
factor: ${per_transfer:${transfer},2,1}
teacher_lr: 0.1           # its α: 0.5 left 7 of 10 teachers at 0% in this coarsened, stochastic surrogate (docs/RESULTS.md)
eval_random_starts: 16    # each student evaluation adds 16 greedy episodes from random unlabelled starts (ω initial): random_start_success_rate
frames:                   # student env frames per algo
  qlearning: 60000
  dqn: 400000            # at 100k 1 of 6 undistilled seeds succeeded; seed 0 first at 380k (docs/distillation.md)
  ddpg: 100000
  td3: 100000
