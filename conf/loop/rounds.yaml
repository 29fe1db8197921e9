# The bidirectional loop (torchrl_automaton/pipeline/rounds.py, conf/train.yaml `loop`): a small
# offline dataset, then the student's own episodes re-learn the DFA where one contradicts it,
# extend the surrogate's counts and re-plan the teacher, every loop.round_frames frames.
mode: rounds
