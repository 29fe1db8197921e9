# The product reward (paper Eq. 4) on the grid domains, the same for teacher and student: the
# schema's defaults, RewardConfig in torchrl_automaton/pipeline/config.py (accept and dead on
# entering those DFA states, both terminal; otherwise k·(γΦ(ω') − Φ(ω)) − step_cost with
# Φ(ω) = −dist(ω, F)/max_dist; docs/training.md). Change one with reward.KEY=, e.g.
# reward.shaping=false for the sparse product reward.
