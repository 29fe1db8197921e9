# The product reward on continuous Dungeon Quest (γ = 0.95): a larger step cost, k = 1 (TD3 was
# measured with it; docs/training.md). Otherwise the schema's defaults (RewardConfig).
step_cost: 0.05
shaping_scale: 1.0
