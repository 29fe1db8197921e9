name: dungeon_quest
# where the surrogate teacher's data comes from (paper: Dungeon Quest abstracts the student's
# data, the appendix domains use their small teacher map)
surrogate_source: student_abstracted
# φ_s of student_abstracted: grid coarsening factor (grids), plane discretization (continuous)
factor: 2
grid_shape: [5, 5]
time_limit: null   # null: the env's default
