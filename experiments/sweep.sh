#!/usr/bin/env bash
# The results sweep of docs/RESULTS.md, in resumable parts, then the report.
#
#   bash experiments/sweep.sh all            # every part, then the report (pip install -e '.[sweep]')
#   bash experiments/sweep.sh dq_qlearning   # one part; `bash experiments/sweep.sh list` names them
#   bash experiments/sweep.sh tabular        # the four tabular parts, two at a time
#   bash experiments/sweep.sh report         # tables, runs.csv and figures from what has finished
#
# Every run has skip_done=true: a part that is started again skips the runs whose summary.json
# already holds their configuration, so an interrupted sweep goes on where it stopped.
# Environment: JOBS runs at a time through the joblib launcher (default 2); SWEEPS holds the
# runs (default docs/results/sweeps/, where git keeps only each run's summary.json,
# student_metrics.csv and timings.json: enough for skip_done and the report, so a fresh clone
# resumes the sweep); DOCS receives the report (default docs/); TEN and FIVE are the seed
# lists; EXTRA adds overrides to every run (e.g. a smaller frame budget, which then changes
# the run directories and must be reported).
set -euo pipefail
cd "$(dirname "$0")/.."
JOBS=${JOBS:-2}
SWEEPS=${SWEEPS:-docs/results/sweeps}
DOCS=${DOCS:-docs}
TEN=${TEN:-0,1,2,3,4,5,6,7,8,9}
FIVE=${FIVE:-0,1,2,3,4}
read -r -a EXTRA <<< "${EXTRA:-}"

multirun() {  # multirun PART OVERRIDES...: one Hydra multirun into $SWEEPS/PART
    local part=$1
    shift
    python experiments/train.py -m "$@" "${EXTRA[@]}" progress=false skip_done=true logger=none \
        hydra/launcher=joblib hydra.launcher.n_jobs="$JOBS" hydra.sweep.dir="$SWEEPS/$part"
}

seeds_of() {  # seeds_of ALGO SEEDS: a tabular algo's seeds as one seed batch per run (one process,
    # seed<N>/ per seed), a deep one's as a Hydra sweep of seed= (a job per seed)
    if [ "$1" = qlearning ]; then echo "seeds=[$2]"; else echo "seed=$2"; fi
}

methods() {  # methods PART ENV ALGO SEEDS: the methods of the comparison
    local part=$1 env=$2 algo=$3 seeds
    seeds=$(seeds_of "$3" "$4")
    # distill=true is the default transfer (lifted: the planned teacher's table over the student's
    # own states as its start); automaton/ keeps the paper's runs made when it was the default.
    # A tabular student's default runs in rounds from 25 episodes (conf/train.yaml, `loop`);
    # oneshot/ is the same method in the one-shot pipeline from 2,000
    multirun "$part/default" env="$env" algo="$algo" "$seeds" distill=true
    if [ "$algo" = qlearning ]; then
        multirun "$part/oneshot" env="$env" algo="$algo" "$seeds" distill=true loop=once
    fi
    multirun "$part/automaton" env="$env" algo="$algo" "$seeds" distill=false
    # the paper's method as written (§4.3, the domain's own surrogate), in the product reward and
    # in its own student setting, the env's reward with ω in the state (as the reference code)
    multirun "$part/paper" env="$env" algo="$algo" "$seeds" distill=true transfer=paper \
        student_reward=product,env
    multirun "$part/baselines" env="$env" algo="$algo" "$seeds" distill=false baseline=qas,crm
    # the oracle of the total env frames: CRM handed the true automaton, no offline data
    multirun "$part/oracle" env="$env" algo="$algo" "$seeds" distill=false baseline=crm dfa_source=ground_truth
    # true_dfa/ keeps the paper's runs made when it was the default
    multirun "$part/true_dfa_default" env="$env" algo="$algo" "$seeds" distill=true dfa_source=ground_truth
}

transfers() {  # transfers PART ENV ALGO SEEDS: the state-level transfer modes, into PART's folder
    local part=$1 env=$2 algo=$3 seeds
    seeds=$(seeds_of "$3" "$4")
    # The state-level modes beside the default (lifted), alone and with CRM, at today's settings.
    multirun "$part/transfer" env="$env" algo="$algo" "$seeds" distill=true transfer=advice
    multirun "$part/crm_transfer" env="$env" algo="$algo" "$seeds" distill=true baseline=crm \
        transfer=lifted,advice
}

part() {
    case $1 in
        dq_qlearning) methods "$1" dungeon_quest qlearning "$TEN" ;;
        ow_qlearning) methods "$1" officeworld qlearning "$TEN" ;;
        bc_qlearning) methods "$1" blind_craftsman qlearning "$FIVE" ;;
        bb_qlearning) methods "$1" building_bridge qlearning "$FIVE" ;;
        dq_dqn) methods "$1" dungeon_quest dqn "$TEN" ;;
        ow_dqn) methods "$1" officeworld dqn "$TEN" ;;
        bc_dqn) methods "$1" blind_craftsman dqn "$FIVE" ;;
        bb_dqn) methods "$1" building_bridge dqn "$FIVE" ;;
        continuous_td3) methods "$1" dungeon_quest_continuous td3 "$FIVE" ;;
        continuous_ddpg) methods "$1" dungeon_quest_continuous ddpg "$FIVE" ;;
        ablations)  # why the paper's transfer helps or not: teacher quality, reward shaping, β schedule, the prior
            P="transfer=paper"  # what these ablate is the paper's method (§4.3), as in the committed runs
            multirun "$1/teacher_alpha" env=dungeon_quest algo=qlearning "seeds=[$TEN]" distill=true $P \
                teacher_method=qlearning env.teacher_lr=0.5
            multirun "$1/sparse" env=dungeon_quest,officeworld algo=qlearning "seeds=[$TEN]" reward.shaping=false \
                distill=false
            multirun "$1/sparse" env=dungeon_quest,officeworld algo=qlearning "seeds=[$TEN]" reward.shaping=false \
                distill=true $P
            multirun "$1/sparse_5" env=blind_craftsman,building_bridge algo=qlearning "seeds=[$FIVE]" \
                reward.shaping=false distill=false
            multirun "$1/sparse_5" env=blind_craftsman,building_bridge algo=qlearning "seeds=[$FIVE]" \
                reward.shaping=false distill=true $P
            multirun "$1/sparse_noinit" env=dungeon_quest algo=qlearning "seeds=[$TEN]" reward.shaping=false \
                distill=true $P distill_init=false
            multirun "$1/rho" env=dungeon_quest algo=qlearning "seeds=[$TEN]" distill=true $P distill_rho=0.9,0.999
            multirun "$1/noinit" env=dungeon_quest algo=qlearning "seeds=[$TEN]" distill=true $P distill_init=false
            multirun "$1/no_prior" env=dungeon_quest_continuous algo=td3 seed="$FIVE" distill=true $P \
                distill_init=false
            multirun "$1/no_prior_ddpg" env=dungeon_quest_continuous algo=ddpg seed="$FIVE" distill=true $P \
                distill_init=false
            multirun "$1/teacher_alpha_td3" env=dungeon_quest_continuous algo=td3 seed="$FIVE" distill=true $P \
                teacher_method=qlearning env.teacher_lr=0.5 ;;
        report)
            python experiments/report.py "$SWEEPS" --out "$DOCS/results/tables.md" --figures "$DOCS/img/results" ;;
        tabular)  # the four tabular parts in two streams at once: most of their multiruns are one
            # seed-batch process, which would leave the second core idle
            ( part dq_qlearning; part bb_qlearning ) &
            local stream=$!
            part ow_qlearning
            part bc_qlearning
            wait "$stream" ;;
        dq_transfer) transfers dq_qlearning dungeon_quest qlearning "$TEN" ;;
        ow_transfer) transfers ow_qlearning officeworld qlearning "$TEN" ;;
        bc_transfer) transfers bc_qlearning blind_craftsman qlearning "$FIVE" ;;
        bb_transfer) transfers bb_qlearning building_bridge qlearning "$FIVE" ;;
        dq_dqn_transfer) transfers dq_dqn dungeon_quest dqn "$TEN" ;;
        ow_dqn_transfer) transfers ow_dqn officeworld dqn "$TEN" ;;
        continuous_td3_transfer) transfers continuous_td3 dungeon_quest_continuous td3 "$FIVE" ;;
        *) echo "unknown part '$1'; the parts: $PARTS report" >&2; exit 2 ;;
    esac
}

PARTS="dq_qlearning ow_qlearning bc_qlearning bb_qlearning ablations dq_dqn ow_dqn bc_dqn bb_dqn continuous_td3 continuous_ddpg
dq_transfer ow_transfer bc_transfer bb_transfer dq_dqn_transfer ow_dqn_transfer continuous_td3_transfer"
case ${1:-} in
    all) for p in $PARTS report; do part "$p"; done ;;
    list) echo "$PARTS report" ;;
    "") echo "usage: bash experiments/sweep.sh all|list|PART..." >&2; exit 2 ;;
    *) for p in "$@"; do part "$p"; done ;;
esac
