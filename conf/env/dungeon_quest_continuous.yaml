# dungeon_quest_continuous: 10.0×10.0 plane; the surrogate discretizes it on grid_shape
name: dungeon_quest_continuous
time_limit: null          # the student env's episode length; null: the env's default
step_cost: 0.05           # = 1 − γ of td3/ddpg: loitering never pays under shaping (docs/training.md)
shaping: true             # product reward: potential shaping γΦ(ω') − Φ(ω) from the DFA
shaping_scale: 1.0        # k of k·(γΦ(ω') − Φ(ω)); the grids' 0.9 is not measured for TD3/DDPG here
random_start: true       # training rows start anywhere (evaluation always from the map's start)
# where the surrogate teacher's data comes from: student_abstracted (student data through φ_s)
# or teacher_env (the small teacher map)
surrogate_source: student_abstracted
factor: 2                 # φ_s of student_abstracted on a grid: coarsening factor
grid_shape: [5, 5]        # φ_s of student_abstracted on the plane: discretization
teacher_frames: 100000    # tabular teacher in surrogate ⊗ DFA
teacher_lr: 0.1           # α 0.5 left the teacher at 1–85% of an optimal 100% in this noisy surrogate (docs/training.md)
frames:                   # student env frames per algo
  qlearning: 60000
  dqn: 100000
  ddpg: 150000
  td3: 150000
