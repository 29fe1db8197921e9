# python experiments/train.py [env=NAME] [algo=qlearning|dqn|ddpg|td3] [distill=true|false]
#                             [baseline=automaton|crm|no_automaton|qas] [seed=N] ...
# Defaults: OfficeWorld, a DQN student distilled from a tabular teacher in the learned surrogate.
defaults:
  - train_schema
  - env: officeworld
  - algo: dqn
  - _self_
  - optional loop: null   # once | rounds (conf/loop/); none chosen: loop.mode below picks one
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
# How often the student's experience flows back. loop=once: collect, learn the DFA and the
# surrogate, plan, transfer, each once. loop=rounds (torchrl_automaton/pipeline/rounds.py): a small
# offline dataset, then the student's own episodes re-learn the DFA where one contradicts it,
# extend the surrogate's counts and re-plan the teacher, every round_frames frames. Where no loop
# is chosen, rounds for the method it is built for on the four grids (a tabular student of the
# learned DFA, started from the planned teacher's lifted table: there it spent 0.09-1.19x the
# total env frames of CRM given the true automaton, 1-4% of the one-shot's; docs/RESULTS.md,
# "Total env frames"), once for every other method, the DQN bare command included
loop:
  mode: ${default_loop:${env.name},${algo.algo},${baseline},${dfa_source},${distill},${transfer},${teacher_method}}
  round_frames: 2048
  replan_on_new_pairs: true
dataset:
  # student-env episodes for the DFA learner (and the surrogate when abstracted): the rounds
  # start from 25 (with the SAT learner the fewest total env frames on every grid)
  episodes: ${per_loop:${loop.mode},2000,25}
  # collect `episodes` more (the next seeds) while fewer succeeded (the rounds: a learner learns
  # no accepting state without a success) ...
  min_successes: ${per_loop:${loop.mode},0,1}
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
