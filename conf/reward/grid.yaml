# The product reward (paper Eq. 4) on the grid domains, the same for teacher and student:
# +accept on entering an accepting DFA state, dead on entering a dead one (both terminal),
# otherwise k·(γΦ(ω') − Φ(ω)) − step_cost with Φ(ω) = −dist(ω, F)/max_dist (docs/training.md).
# The schema's defaults (RewardConfig, pipeline/config.py), stated; reward.shaping=false is the
# sparse product reward.
shaping_scale: 0.9        # k: below 1, loitering in ω always costs at step_cost = 1 − γ (docs/training.md)
