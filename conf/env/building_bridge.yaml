# building_bridge: 20×20 student, 8×8 teacher map
name: building_bridge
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
  qlearning: 150000
  dqn: 600000            # was 200k; at 600k seed 0 (undistilled) first succeeded at 480k, stable from 540k (docs/RESULTS.md)
  ddpg: 100000
  td3: 100000
