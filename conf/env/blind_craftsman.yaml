# blind_craftsman: 12×12 student, 6×6 teacher map
name: blind_craftsman
time_limit: null          # the student env's episode length; null: the env's default
step_cost: 0.01           # product reward per non-terminal step (see docs/training.md)
shaping: true             # product reward: potential shaping γΦ(ω') − Φ(ω) from the DFA
shaping_scale: 0.9        # k of k·(γΦ(ω') − Φ(ω)): below 1, loitering in ω always costs at step_cost = 1 − γ (docs/training.md)
random_start: false       # training rows start anywhere (evaluation always from the map's start)
# where the surrogate teacher's data comes from: student_abstracted (student data through φ_s)
# or teacher_env (the small teacher map)
surrogate_source: teacher_env
factor: 2                 # φ_s of student_abstracted on a grid: coarsening factor
grid_shape: [5, 5]        # φ_s of student_abstracted on the plane: discretization
teacher_frames: 20000     # tabular teacher in surrogate ⊗ DFA
teacher_lr: 0.5           # its α: the teacher map is deterministic
frames:                   # student env frames per algo
  qlearning: 100000
  dqn: 400000            # with γ 0.95 (conf/env_algo/blind_craftsman_dqn.yaml): 2 seeds reached 100% at 210k and 300k of 300k
  ddpg: 100000
  td3: 100000
