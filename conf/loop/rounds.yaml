# @package _global_
# The bidirectional loop (torchrl_automaton/pipeline/rounds.py, docs/RESULTS.md "Total env frames"):
# a small offline dataset, then the student's own episodes re-learn the DFA where one contradicts
# it, extend the surrogate's counts and re-plan the teacher, every loop.round_frames frames.
loop:
  mode: rounds
  round_frames: 2048
  replan_on_new_pairs: true
dataset:
  episodes: 100
  min_successes: 1        # RPNI learns no accepting state without a success: grow the data by 100 until one
