# @package _global_
# The bidirectional loop (torchrl_automaton/pipeline/rounds.py, docs/RESULTS.md "Total env frames"):
# a small offline dataset, then the student's own episodes re-learn the DFA where one contradicts
# it, extend the surrogate's counts and re-plan the teacher, every loop.round_frames frames.
loop:
  mode: rounds
  round_frames: 2048
  replan_on_new_pairs: true
dataset:
  episodes: 25            # with the SAT learner the loop from 25 episodes spent the fewest total env frames on every grid (docs/RESULTS.md, "Total env frames")
  min_successes: 1        # a learner learns no accepting state without a success: grow the data by 25 until one
