# dungeon_quest: 10×10 student, 5×5 teacher map; the surrogate abstracts the student's data (paper §5)
name: dungeon_quest
time_limit: null          # the student env's episode length; null: the env's default
step_cost: 0.01           # product reward per non-terminal step (see docs/training.md)
shaping: true             # product reward: potential shaping γΦ(ω') − Φ(ω) from the DFA
shaping_scale: 0.9        # k of k·(γΦ(ω') − Φ(ω)): below 1, loitering in ω always costs at step_cost = 1 − γ (docs/training.md)
random_start: false       # training rows start anywhere (evaluation always from the map's start)
# where the surrogate teacher's data comes from: student_abstracted (student data through φ_s)
# or teacher_env (the small teacher map)
surrogate_source: student_abstracted
factor: 2                 # φ_s of student_abstracted on a grid: coarsening factor
grid_shape: [5, 5]        # φ_s of student_abstracted on the plane: discretization
teacher_frames: 20000     # tabular teacher in surrogate ⊗ DFA
teacher_lr: 0.1           # its α: 0.5 left 7 of 10 teachers at 0% in this coarsened, stochastic surrogate (docs/RESULTS.md)
frames:                   # student env frames per algo
  qlearning: 60000
  dqn: 400000            # at 100k 1 of 6 undistilled seeds succeeded; seed 0 first at 380k (docs/distillation.md)
  ddpg: 100000
  td3: 100000
