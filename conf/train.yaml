# python experiments/train.py [env=NAME] [algo=qlearning|dqn|ddpg|td3] [distill=true|false]
#                             [baseline=automaton|crm|no_automaton|qas] [seed=N] ...
# Defaults: OfficeWorld, a DQN student distilled from a tabular teacher in the learned surrogate.
defaults:
  - train_schema
  - env: officeworld
  - algo: dqn
  - _self_
  - loop: once        # once | rounds (the bidirectional loop: the student's episodes re-learn the DFA and the surrogate); after _self_: rounds sets its dataset size
  - optional env_algo: ${env}_${algo}   # conf/env_algo/<env>_<algo>.yaml: what one pair needs (over this file too)

seed: 0
seeds: null               # e.g. '[0,1,2]': these seeds in one process, each into seed<N>/ under the run dir (tabular students train as one batch)
baseline: automaton       # automaton (env ⊗ DFA) | crm | no_automaton | qas
distill: true             # transfer the teacher's knowledge to the student (baseline=automaton or crm)
transfer: lifted           # lifted (the teacher's table through φ_s as the student's start) | advice (Φ = V_T(φ_s(s), ω) in the reward) | paper (§4.3: Q_avg blend + init); lifted/advice read the student-abstracted surrogate (conf/env)
# ε at the start of a discrete student that starts from the teacher's values (null: algo.eps_init):
# the state-level transfers start at algo.eps_end, the paper's at algo.eps_init
transfer_epsilon: ${per_transfer:${transfer},null,${oc.select:algo.eps_end,null}}
# uniform-random frames before the first update of a student that starts from the teacher (null:
# algo.init_random_frames); conf/env_algo/dungeon_quest_continuous_td3.yaml sets 0 for the state-level transfers
transfer_random_frames: null
# Fine-tuning a DQN student that starts from the teacher's table (transfer=lifted; null: algo.*).
# The planned start is the data's Bellman fixed point: its TD gradients are ~6e-5 RMS (~9e-3 for
# a network that still has to learn), and Adam at algo.lr with ε 1e-8 turns them into full-size
# steps that flip ties of one step's discount (docs/RESULTS.md, "Deep students keep their start")
transfer_lr: ${when:${transfer},lifted,${when:${algo.algo},dqn,5.0e-5}}
transfer_adam_eps: ${when:${transfer},lifted,${when:${algo.algo},dqn,1.0e-3}}
# ... and the share of each replay batch drawn from the offline dataset (RLPD's symmetric sampling)
transfer_offline_ratio: ${when:${transfer},lifted,${when:${algo.algo},dqn,0.5}}
student_reward: product   # product (the DFA product reward: reward.*) | env (the env's own reward, ω in the state; transfer=paper)
distill_rho: 0.99         # transfer=paper: β = ρ^η, the teacher's weight decays with the student's visits of (ω, σ)
distill_rho_per: sample   # transfer=paper: ρ decays β per sampled replay entry (the reference's) | visit (per env frame: ρ^(1/samples per frame) per sample)
distill_init: true        # transfer=paper: start from the teacher: qlearning table from Q_avg, ddpg/td3 critic+actor prior, dqn Q prior (student_abstracted only)
dfa_source: learned       # learned (RPNI) | ground_truth (ablation)
teacher_method: planning  # planning (value iteration in surrogate ⊗ DFA: at the surrogate's optimum) | qlearning (the paper's: teacher.* below)
teacher_gap_warning: 0.01 # warn when the teacher's exact success is this far below the surrogate's optimum
dataset:
  episodes: 2000          # student-env episodes for RPNI (and the surrogate when abstracted)
  min_successes: 0        # collect `episodes` more (the next seeds) while fewer succeeded (conf/loop/rounds.yaml: 1) ...
  max_episodes: 2000      # ... up to this many episodes in all
  batch_size: 1024        # env rows collecting in parallel
  explorer_fraction: 0.75 # share of episodes driven by the subgoal explorer (rest: uniform)
  epsilon: 0.3            # random-action rate of explorer episodes
automaton:
  learner: sat            # the rpni stage's learner: sat (the smallest consistent DFA) | rpni | edsm (evidence-driven state merging); docs/RESULTS.md, identification curves
collapse_repeats: false   # RPNI traces: merge repeated symbols
surrogate:
  episodes: 2000          # teacher-map episodes when env.surrogate_source=teacher_env
  alpha: 0.0              # Laplace smoothing of the counts
  support: observed       # all | observed
teacher:                  # tabular Q-learning in surrogate ⊗ DFA (planning uses γ, and total_frames of ε=eps_end experience)
  algo: qlearning
  total_frames: ${env.teacher_frames}
  target_update: none
  replay: false
  batch_size: 64          # one table update per collected batch; 1: online
  buffer_size: ${env.teacher_frames}   # its whole experience feeds AutomatonQ
  lr: ${env.teacher_lr}
  gamma: ${algo.gamma}
  frames_per_batch: 64
  num_envs: 16
  eps_end: 0.1
  eps_frames: ${fraction:${.total_frames},0.5}
  eval_every: ${fraction:${.total_frames},0.25}
  eval_episodes: 16
dataset_path: null        # reuse: an earlier run's dataset/ folder
dfa_path: null            # reuse: an earlier run's dfa.json
teacher_path: null        # reuse: an earlier run's teacher.pt (holds its AutomatonQ)
stop_after: null          # collect | rpni | surrogate | teacher: run the stages up to it only
logger: csv               # csv | tensorboard | none (torchrl.record.loggers, under logs/)
checkpoint_every: 50000   # student frames between resumable checkpoints
resume: false            # continue the run in this run directory from its student checkpoint
overwrite: false         # a fresh run may replace another run's artifacts in this run directory
skip_done: false         # return at once if this run directory's summary.json has this config
progress: true            # tqdm bar per training stage

hydra:
  run:
    dir: outputs/train/${env.name}/${algo.algo}-${baseline}-distill_${distill}${transfer_tag:${distill},${transfer}}-${dfa_source}${loop_tag:${loop.mode}}/${seed_tag:${seed},${seeds}}
  sweep:
    dir: multirun/train
    subdir: ${hydra.job.override_dirname}
  job:
    chdir: false
