# @package _global_
# Continuous Dungeon Quest with the TD3 student (train.yaml picks this file for
# env=dungeon_quest_continuous algo=td3). The state-level transfers read a 10×10 φ_s, whose cells
# are centred on the item discs, and the actor starts by executing the teacher's greedy moves;
# on the paper's 5×5 φ_s a cell cannot say where its disc is, and an actor greedy on the fitted
# critic followed the fit's noise (docs/training.md, "TD3: an actor that executes the teacher").
# Such an actor's start is not spent on uniform-random actions first: with 5,000 of them, 7 of the
# 10 evaluations at 15k and 30k frames (5 seeds) were at 0%; without them, 3 of 10.
# transfer=paper keeps the paper's 5×5 φ_s, the actor greedy on the critic and the random frames;
# advice reads the grid and has no start from the teacher for the other two to apply to.
transfer_random_frames: ${per_transfer:${transfer},null,0}
env:
  grid_shape: ${per_transfer:${transfer},[5,5],[10,10]}
algo:
  actor_start: ${per_transfer:${transfer},ascent,clone}
