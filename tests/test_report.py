"""``experiments/report.py``: rliable-style statistics across seeds, on hand-made runs."""

from __future__ import annotations

import csv
import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("report_script", ROOT / "experiments" / "report.py")
report = sys.modules.setdefault("report_script", importlib.util.module_from_spec(spec))
spec.loader.exec_module(report)

finite = st.floats(-1e6, 1e6, allow_nan=False)


@given(st.lists(finite, min_size=1, max_size=40))
def test_iqm_lies_between_the_quartiles_and_ignores_order(values):
    x = np.array(values)
    result = report.iqm(x)
    assert np.quantile(x, 0.25) - 1e-6 <= result <= np.quantile(x, 0.75) + 1e-6
    assert report.iqm(x[::-1]) == pytest.approx(result)


def test_iqm_trims_a_quarter_from_each_end():
    assert report.iqm(np.array([100.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, -100.0])) == pytest.approx(3.5)
    assert report.iqm(np.array([[1.0, 2.0, 3.0, 4.0], [0.0, 0.0, 0.0, 8.0]]), axis=1).tolist() == [2.5, 0.0]


@settings(max_examples=30, deadline=None)
@given(st.lists(st.lists(finite, min_size=1, max_size=12), min_size=1, max_size=4))
def test_bootstrap_interval_brackets_resampled_statistics(strata):
    arrays = [np.array(s) for s in strata]
    centre, low, high = report.bootstrap_ci(arrays)
    pooled = np.concatenate(arrays)
    assert low <= high
    assert pooled.min() - 1e-6 <= low and high <= pooled.max() + 1e-6
    assert report.bootstrap_ci(arrays) == (centre, low, high)  # fixed generator: reproducible


def test_bootstrap_of_constant_runs_is_a_point():
    assert report.bootstrap_ci([np.full(5, 0.9), np.full(3, 0.9)]) == pytest.approx((0.9, 0.9, 0.9))


def test_bootstrap_interval_is_the_2_5_and_97_5_percentiles_of_the_resampled_statistic():
    # A statistic that ignores the resample and returns 0, 1, ..., RESAMPLES − 1 pins the
    # interval to the percentiles taken, whatever the generator draws.
    def ranks(values, axis=None):
        return np.arange(report.RESAMPLES, dtype=float) if axis is not None else -1.0

    centre, low, high = report.bootstrap_ci([np.zeros(3), np.ones(2)], statistic=ranks)
    resampled = np.arange(report.RESAMPLES, dtype=float)
    assert centre == -1.0  # the statistic of the pooled runs, not of a resample
    assert (low, high) == (np.percentile(resampled, 2.5), np.percentile(resampled, 97.5))


def test_bootstrap_resamples_within_each_stratum():
    # One env's single run scored 0, another's nine scored 1: a stratified resample always holds
    # one 0 and nine 1s, whose IQM is 1. Pooled resampling would draw several 0s now and then.
    assert report.bootstrap_ci([np.zeros(1), np.ones(9)]) == (1.0, 1.0, 1.0)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.tuples(finite, st.integers(1, 6)), min_size=1, max_size=4))
def test_bootstrap_of_constant_strata_is_a_point(strata):
    # Each stratum's runs agree (they may differ between strata): every stratified resample is a
    # permutation of the pooled runs, so the mean of each resample is the pooled mean.
    arrays = [np.full(n, value) for value, n in strata]
    centre, low, high = report.bootstrap_ci(arrays, statistic=np.mean)
    assert low == pytest.approx(centre, abs=1e-6) and high == pytest.approx(centre, abs=1e-6)


def fake_run(root: Path, env: str, method: dict, seed: int, success: list[float], commit: str | None = None) -> None:
    out = root / f"{env}-{method['baseline']}-{method['distill']}-{seed}"
    out.mkdir(parents=True)
    frames = [i * 1000 for i in range(len(success))]
    first = next((f for f, s in zip(frames, success) if s >= 0.9), None)
    rows = [{"frames": f, "grad_steps": f, "success_rate": s, "reward_per_episode": s, "steps_per_episode": 10.0,
             "reward_per_step": s / 10} for f, s in zip(frames, success)]
    with open(out / "student_metrics.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    summary = {"config": {"env": {"name": env, "shaping_scale": 0.9}, "algo": {"algo": "qlearning"}, "seed": seed,
                          "dfa_source": "learned", "automaton": {"learner": "sat"}, **method},
               "dataset": {"steps": 5000}, "dfa": {"states": 8, "equivalent_to_truth": seed != 2},
               "student": {"frames_to_90": first, "success_auc": 0.5, **rows[-1]}}
    if commit is not None:
        summary["code"] = {"commit": commit, "modified": False}
    if method["distill"]:  # seed 0's exact success overrides its greedy evaluation
        summary["teacher"] = {"success_rate": 0.5 if seed == 1 else 1.0,
                              **({"success_exact": 0.95} if seed == 0 else {})}
    (out / "summary.json").write_text(json.dumps(summary))
    (out / "timings.json").write_text(json.dumps({"teacher": 3.0, "student": 12.0 + seed}))


def test_a_rounds_run_is_reported_with_the_dfa_it_ended_with(tmp_path):
    fake_run(tmp_path, "dungeon_quest", {"baseline": "automaton", "distill": True, "loop": {"mode": "rounds"}}, 2,
             [1.0])
    path = next(tmp_path.rglob("summary.json"))
    summary = json.loads(path.read_text())  # the first DFA: 8 states, not the truth (seed 2)
    summary["rounds"] = {"dfa_states": 5, "equivalent_to_truth": True, "relearns": 3}
    path.write_text(json.dumps(summary))
    (run,) = report.load_runs([tmp_path])
    assert (run["dfa_states"], run["dfa_equivalent"], run["method"]) == (5, True, "distill (rounds)")


def test_report_tables_figures_and_per_seed_csv(tmp_path, capsys):
    distill, plain = {"baseline": "automaton", "distill": True}, {"baseline": "automaton", "distill": False}
    for seed in range(3):
        fake_run(tmp_path / "sweep", "dungeon_quest", distill, seed, [0.0, 1.0, 1.0],
                 commit=("a" if seed else "b") * 40)
        fake_run(tmp_path / "sweep", "dungeon_quest", plain, seed, [0.0, 0.0, 1.0 if seed else 0.0])
    out = tmp_path / "docs" / "tables.md"
    out.parent.mkdir()
    assert report.main([str(tmp_path / "sweep"), "--out", str(out), "--figures", str(tmp_path / "fig")]) == 0
    text = out.read_text()
    assert text == capsys.readouterr().out.rstrip("\n") + "\n"
    distill_row = next(line for line in text.splitlines() if "| distill |" in line)
    plain_row = next(line for line in text.splitlines() if "| no_distill |" in line)
    assert "| 1k [1k, 1k] | 6k [6k, 6k] | 3/3 |" in distill_row  # with the dataset's 5,000 offline frames
    assert "| 2k [2k, 2k] | 7k [7k, 7k] | 2/3 |" in plain_row  # a run that never gets there: its budget
    assert "| 2/3 |" in plain_row and "[8] (2/3)" in plain_row  # seed 2's DFA differs from the truth
    assert distill_row.endswith("| 2/3 | 13 |") and plain_row.endswith("| — | 13 |")  # teachers ≥ 90%, student s
    with open(out.with_name("runs.csv"), newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 6 and {r["frames_to_90"] for r in rows if r["method"] == "no_distill"} == {"2000"}
    assert sorted(r["teacher_success"] for r in rows if r["method"] == "distill") == ["0.5", "0.95", "1.0"]
    assert {r["student_s"] for r in rows} == {"12.0", "13.0", "14.0"} and {r["collect_s"] for r in rows} == {""}
    stage_row = next(line for line in text.splitlines() if line.startswith("| dungeon_quest | qlearning | distill |")
                     and line.count("|") == 10)
    assert stage_row.endswith("| — | — | — | 3.0 | 13.0 | 16 |")  # medians; collect/rpni/surrogate not run
    # per env and algo, against the student's frames and against every env frame
    assert sorted(f.name for f in (tmp_path / "fig").iterdir()) == ["dungeon_quest_qlearning.png",
                                                                     "dungeon_quest_qlearning_total.png"]
    runs = report.load_runs([tmp_path / "sweep"])
    student, total = report.curve_bands(runs), report.curve_bands(runs, total=True)
    label = "qlearning distill"
    assert [f + 5000 for f in student[label]["success_rate"][0]] == total[label]["success_rate"][0]
    assert student[label]["success_rate"][1:] == total[label]["success_rate"][1:]
    assert (tmp_path / "fig" / "dungeon_quest_qlearning.png").read_bytes()[:4] == b"\x89PNG"
    # the distilled row mixes two code versions; the plain runs, from before commits were recorded, one
    assert "* dungeon_quest, qlearning, distill: aaaaaaa × 2, bbbbbbb × 1" in text.splitlines()
    assert "no_distill:" not in text
    assert sorted(r["commit"] for r in rows) == ["a" * 40] * 2 + ["b" * 40] + ["unknown"] * 3


def test_method_names_spell_out_ablations():
    base = {"baseline": "automaton", "distill": True, "dfa_source": "learned", "distill_rho": 0.99,
            "distill_init": True, "algo": {"algo": "qlearning"}, "env": {}, "reward": {"shaping": True},
            "automaton": {"learner": "sat"}}
    # the learner where it is not today's; a run stored before the option learned with RPNI
    assert report.method_name({**base, "automaton": {"learner": "rpni"}}) == "distill (RPNI)"
    assert report.method_name({k: v for k, v in base.items() if k != "automaton"}) == "distill (RPNI)"
    # the bidirectional loop, the dataset's size where it is not the loop's default, the learner
    loop = {**base, "distill": False, "baseline": "crm", "loop": {"mode": "rounds"}, "dataset": {"episodes": 0}}
    assert report.method_name(loop) == "crm (rounds, 0 episodes)"
    assert report.method_name({**loop, "dataset": {"episodes": 100}}) == "crm (rounds, 100 episodes)"
    assert report.method_name({**loop, "dataset": {"episodes": 25}, "automaton": {"learner": "edsm"}}) \
        == "crm (rounds, EDSM)"
    assert report.method_name({**loop, "loop": {"mode": "once"}, "dataset": {"episodes": 2000}}) == "crm"
    old = {k: v for k, v in base.items() if k != "reward"}  # stored before the reward node: it sat in env
    assert report.method_name(base) == "distill"
    assert report.method_name({**base, "distill": False, "dfa_source": "ground_truth"}) == "no_distill (true DFA)"
    assert report.method_name({**base, "distill_rho": 0.9, "reward": {"shaping": False}}) == \
        "distill (ρ=0.9, no shaping)"
    assert report.method_name({**old, "distill_rho": 0.9, "env": {"name": "officeworld", "shaping": False}}) == \
        "distill (ρ=0.9, no shaping)"
    assert report.method_name({**base, "baseline": "qas", "distill": False}) == "qas"
    assert report.method_name({**base, "distill_init": False}) == "distill (no table init)"
    assert report.method_name({**base, "distill_init": False, "algo": {"algo": "td3", "actor_penalty_margin": 1.5}}) \
        == "distill (no prior)"
    assert report.method_name({**base, "distill_init": False, "algo": {"algo": "dqn"}}) == "distill"
    anchored = {"algo": "td3", "actor_penalty_margin": 1.5, "actor_anchor": 1.0, "actor_anchor_frames": 100000}
    assert report.method_name({**base, "distill_init": False, "algo": anchored}) == \
        "distill (actor anchor 1 over 100,000 frames, no prior)"
    lifted = {**base, "algo": {"algo": "dqn"}, "env": {"surrogate_source": "student_abstracted"}}
    assert report.method_name({**lifted, "distill_init": False}) == "distill (no prior)"
    # a teacher α other than the one the env's config sets (conf/env/dungeon_quest.yaml: 0.1)
    dungeon = {**old, "env": {"name": "dungeon_quest", "shaping": True, "shaping_scale": 0.9}}
    assert report.method_name({**dungeon, "teacher": {"lr": 0.5}}) == "distill (teacher α=0.5)"
    assert report.method_name({**dungeon, "teacher": {"lr": 0.1}}) == "distill"
    assert report.method_name({**dungeon, "distill": False, "teacher": {"lr": 0.5}}) == "no_distill"
    assert report.method_name({**old, "env": {"name": "officeworld", "shaping_scale": 0.9},
                               "teacher": {"lr": 0.5}}) == "distill"
    # a shaping scale other than the env's (conf/env: 0.9 on the grids, 1 on the plane); runs made
    # before shaping_scale existed had 1
    assert report.method_name({**dungeon, "env": {"name": "dungeon_quest"}}) == "distill (shaping ×1)"
    assert report.method_name({**dungeon, "env": {"name": "dungeon_quest", "shaping_scale": 0.5}}) == \
        "distill (shaping ×0.5)"
    assert report.method_name({**old, "env": {"name": "dungeon_quest_continuous"}}) == "distill"
    # today's runs: the reward node, against the option the env yaml chooses (conf/reward/)
    assert report.method_name({**base, "env": {"name": "dungeon_quest_continuous"},
                               "reward": {"shaping_scale": 1.0}}) == "distill"
    assert report.method_name({**base, "env": {"name": "dungeon_quest_continuous"},
                               "reward": {"shaping_scale": 0.9}}) == "distill (shaping ×0.9)"
    assert report.method_name({**base, "env": {"name": "dungeon_quest"}, "reward": {"shaping_scale": 0.9}}) == \
        "distill"
    assert report.method_name({**base, "env": {"name": "dungeon_quest"}, "reward": {"shaping_scale": 0.5}}) == \
        "distill (shaping ×0.5)"
    assert report.method_name({**base, "env": {"name": "dungeon_quest"}, "reward": {"shaping": False}}) == \
        "distill (no shaping)"
    assert report.method_name({**dungeon, "env": {"name": "dungeon_quest", "shaping": False}}) == \
        "distill (no shaping)"
    # which teacher: runs without teacher_method had the Q-learning teacher; a planned one's α means nothing
    assert report.method_name({**base, "teacher_method": "planning"}) == "distill (planned teacher)"
    assert report.method_name({**dungeon, "teacher_method": "planning", "teacher": {"lr": 0.5}}) == \
        "distill (planned teacher)"
    assert report.method_name({**base, "teacher_method": "qlearning"}) == "distill"
    assert report.method_name({**base, "distill": False, "teacher_method": "planning"}) == "no_distill"


def test_method_names_say_the_transfer_mode_and_its_setting():
    base = {"baseline": "automaton", "distill": True, "dfa_source": "learned",
            "automaton": {"learner": "sat"}, "algo": {"algo": "qlearning"},
            "env": {"surrogate_source": "student_abstracted"}, "reward": {"shaping": True},
            "teacher_method": "planning"}
    assert report.method_name({**base, "transfer": "lifted"}) == "lifted (planned teacher)"
    assert report.method_name({**base, "transfer": "advice", "baseline": "crm"}) == "crm + advice (planned teacher)"
    assert report.method_name({**base, "transfer": "paper"}) == "distill (planned teacher)"
    assert report.method_name({**base, "transfer": "advice", "distill": False, "baseline": "crm"}) == "crm"
    paper = {**base, "transfer": "paper", "teacher_method": "qlearning", "student_reward": "env",
             "env": {"surrogate_source": "teacher_env"}}
    assert report.method_name(paper) == "distill (teacher map, env reward)"
    assert report.method_name({**base, "transfer": "lifted", "transfer_epsilon": 0.3}) == \
        "lifted (planned teacher, ε₀=0.3)"
    # a run made before transfer existed is the paper's method
    assert report.method_name({k: v for k, v in base.items() if k != "teacher_method"}) == "distill"
    # the tabular update batch where it is not conf/algo/qlearning.yaml's (64): the online runs before it
    online = {**base, "transfer": "lifted", "algo": {"algo": "qlearning", "batch_size": 1}}
    assert report.method_name(online) == "lifted (online updates, planned teacher)"
    assert report.method_name({**online, "algo": {"algo": "qlearning", "batch_size": 64}}) == "lifted (planned teacher)"
    assert report.method_name({**online, "algo": {"algo": "qlearning", "batch_size": 8}}) == \
        "lifted (update batch 8, planned teacher)"
    learned = {**base, "transfer": "paper", "teacher_method": "qlearning",
               "algo": {"algo": "td3", "actor_penalty": 0.01, "actor_penalty_margin": 1.5}}
    assert report.method_name({**learned, "teacher": {"batch_size": 1}}) == "distill (online teacher)"
    assert report.method_name({**learned, "teacher": {"batch_size": 64}}) == "distill"
    # the actor penalty's margin where it is not conf/algo/td3.yaml's (1.5): the runs before it had none
    before = {**learned, "teacher": {"batch_size": 64}, "algo": {"algo": "td3", "actor_penalty": 0.01}}
    assert report.method_name(before) == "distill (actor penalty on u²)"
    assert report.method_name({**before, "algo": {"algo": "td3", "actor_penalty": 0.01,
                                                  "actor_penalty_margin": 2.0}}) == "distill (actor penalty margin 2)"
    assert report.method_name({**before, "algo": {"algo": "ddpg", "actor_penalty": 0.01}}) == "distill"  # ddpg: none
    assert report.method_name({**before, "algo": {"algo": "td3", "actor_penalty": 0.0}}) == "distill"  # no penalty


def test_method_names_say_a_phi_s_or_starting_epsilon_that_is_not_todays():
    # today's lifted start on a grid: the student's own states (factor 1), ε from algo.eps_end
    today = {"baseline": "automaton", "distill": True, "dfa_source": "learned",
             "automaton": {"learner": "sat"}, "teacher_method": "planning",
             "algo": {"algo": "qlearning", "eps_init": 1.0, "eps_end": 0.1}, "transfer": "lifted",
             "transfer_epsilon": 0.1, "reward": {"shaping": True, "shaping_scale": 0.9},
             "env": {"name": "officeworld", "surrogate_source": "student_abstracted", "factor": 1}}
    assert report.method_name(today) == "lifted (planned teacher)"
    before = {**today, "transfer_epsilon": None, "env": {**today["env"], "factor": 2}}
    assert report.method_name(before) == "lifted (planned teacher, φ_s 2×2, ε₀=1.0)"
    # advice has no start from the teacher, so no starting ε to name
    assert report.method_name({**before, "transfer": "advice"}) == "advice (planned teacher, φ_s 2×2)"
    # the paper's transfer on Dungeon Quest reads its 2×2 surrogate and the full ε schedule today
    paper = {**today, "transfer": "paper", "transfer_epsilon": None,
             "env": {"name": "dungeon_quest", "surrogate_source": "student_abstracted", "factor": 2}}
    assert report.method_name(paper) == "distill (planned teacher)"
    assert report.method_name({**paper, "env": {**paper["env"], "factor": 1}}) == "distill (planned teacher, φ_s 1×1)"
    # a user env (no conf/env yaml): its lifted start at its own eps_end is today's default too
    user = {**today, "env": {"name": "doorkey", "surrogate_source": "student_abstracted", "factor": 2},
            "reward": {"shaping": True, "shaping_scale": 0.9}}  # the schema's k: a user env's yaml is not read
    assert report.method_name(user) == "lifted (planned teacher)"
    assert report.method_name({**user, "transfer_epsilon": 0.5}) == "lifted (planned teacher, ε₀=0.5)"
    # a user env's run from before its k followed the grids' (the schema's 1.0 then)
    assert report.method_name({**user, "reward": {"shaping": True, "shaping_scale": 1.0}}) == \
        "lifted (planned teacher, shaping ×1)"


def test_offline_frames_add_the_teacher_maps_frames_and_only_those():
    dataset = {"dataset": {"steps": 5000}}
    teacher_map = {"surrogate": {"source": "teacher_env", "transitions": 700}}
    abstracted = {"surrogate": {"source": "student_abstracted", "transitions": 5000}}  # counted from the dataset
    assert report.offline_frames({**dataset, **teacher_map}) == 5700
    assert report.offline_frames({**dataset, **abstracted}) == 5000
    assert report.offline_frames(teacher_map) == 700  # a true-DFA run collects no dataset, only the teacher map
    assert report.offline_frames({}) == 0  # a plain run with the true DFA spends no offline frames


def test_report_refuses_a_directory_without_runs(tmp_path):
    with pytest.raises(SystemExit):
        report.main([str(tmp_path)])


def test_tables_do_not_depend_on_the_order_of_the_sweep_paths(tmp_path):
    # the across-env rows resample each env's seeds in turn from one generator: a path order
    # that changed the order of the strata used to change their intervals
    plain = {"baseline": "automaton", "distill": False}
    finals = {"dungeon_quest": [0.51, 0.95, 0.14, 0.95, 0.31], "officeworld": [0.42, 0.83, 0.41],
              "blind_craftsman": [0.55, 0.03]}  # values whose interval moved with the order of the strata
    for part, (env, values) in zip("abc", finals.items()):
        for seed, final in enumerate(values):
            fake_run(tmp_path / part, env, plain, seed, [0.0, final])
    texts = []
    for order in ("abc", "cab", "bca"):
        report.main([str(tmp_path / p) for p in order] + ["--out", str(tmp_path / f"{order}.md")])
        texts.append((tmp_path / f"{order}.md").read_text())
    assert "| qlearning | no_distill | 3 | 10 |" in texts[0]
    assert texts[0] == texts[1] == texts[2]


def test_method_names_say_a_continuous_students_grid_and_actor_start():
    # conf/env_algo/dungeon_quest_continuous_td3.yaml: the state-level transfers read a 10×10 φ_s
    # and clone the actor; the paper's keeps 5×5 and the actor greedy on the critic
    base = {"baseline": "automaton", "distill": True, "dfa_source": "learned",
            "automaton": {"learner": "sat"}, "teacher_method": "planning",
            "reward": {"shaping": True, "shaping_scale": 1.0}, "transfer": "lifted",  # conf/reward/continuous.yaml's
            "env": {"name": "dungeon_quest_continuous", "surrogate_source": "student_abstracted",
                    "grid_shape": [10, 10]},
            "algo": {"algo": "td3", "actor_penalty": 0.01, "actor_penalty_margin": 1.5, "actor_start": "clone",
                     "init_random_frames": 5000},
            "transfer_random_frames": 0}
    assert report.method_name(base) == "lifted (planned teacher)"
    # a start from the teacher spent on algo.init_random_frames of uniform actions first (null)
    assert report.method_name({**base, "transfer_random_frames": None}) == \
        "lifted (planned teacher, 5,000 random frames)"
    no_random = {**base, "transfer_random_frames": None, "algo": {**base["algo"], "init_random_frames": 0}}
    assert report.method_name(no_random) == "lifted (planned teacher)"  # the frames it took, however set
    before = {**base, "env": {**base["env"], "grid_shape": [5, 5]}, "transfer_random_frames": None,
              "algo": {k: v for k, v in base["algo"].items() if k != "actor_start"}}  # the runs before 2026-12-21
    assert report.method_name(before) == \
        "lifted (planned teacher, φ_s 5×5, actor greedy on the critic, 5,000 random frames)"
    paper = {**before, "transfer": "paper"}
    assert report.method_name(paper) == "distill (planned teacher)"
    assert report.method_name({**paper, "algo": base["algo"]}) == "distill (planned teacher, actor cloned)"
    assert report.method_name({**paper, "distill_init": False, "algo": base["algo"]}) == \
        "distill (planned teacher, no prior)"  # no prior: no actor start to name
    # advice has no actor start, only the grid
    assert report.method_name({**before, "transfer": "advice"}) == "advice (planned teacher, φ_s 5×5)"
    # DDPG keeps the paper's grid and the actor greedy on the critic in every transfer
    ddpg = {**before, "algo": {"algo": "ddpg", "actor_penalty": 0.01, "init_random_frames": 5000}}
    assert report.method_name(ddpg) == "lifted (planned teacher)"


def test_report_names_the_runs_it_leaves_out_unfinished(tmp_path, capsys):
    plain = {"baseline": "automaton", "distill": False}
    for seed in range(2):
        fake_run(tmp_path / "sweep", "dungeon_quest", plain, seed, [0.0, 1.0])
    killed = tmp_path / "sweep" / "killed"  # started (run.json), never finished (no summary.json)
    killed.mkdir()
    (killed / "run.json").write_text("{}")
    (tmp_path / "sweep" / "dungeon_quest-automaton-False-0" / "run.json").write_text("{}")  # finished: not named
    out = tmp_path / "tables.md"
    assert report.main([str(tmp_path / "sweep"), "--out", str(out)]) == 0
    text = out.read_text()
    assert "| dungeon_quest | qlearning | no_distill | 2 |" in text
    left_out = text.split("Left out: 1 unfinished run (a `run.json` but no `summary.json`")[1]
    assert f"* {killed}\n" in left_out and "dungeon_quest-automaton-False-0" not in left_out
    with pytest.raises(SystemExit):  # nothing finished: the error names the unfinished run
        report.main([str(killed)])
    assert str(killed) in capsys.readouterr().err


def test_method_names_say_how_a_dqn_start_was_fine_tuned_and_name_rlpd():
    base = {"baseline": "automaton", "distill": True, "dfa_source": "learned",
            "automaton": {"learner": "sat"}, "teacher_method": "planning",
            "reward": {"shaping": True, "shaping_scale": 0.9}, "transfer": "lifted", "transfer_epsilon": 0.3,
            "env": {"name": "officeworld", "surrogate_source": "student_abstracted", "factor": 1},
            "algo": {"algo": "dqn", "lr": 5e-4, "eps_end": 0.3, "init_random_frames": 2000, "adam_eps": 1e-8,
                     "offline_ratio": 0.0},
            "transfer_lr": 5e-5, "transfer_adam_eps": 1e-3, "transfer_offline_ratio": 0.5}
    assert report.method_name(base) == "lifted (planned teacher, prior fit 3,000 steps)"  # before prior_steps
    base["algo"]["prior_steps"] = 20000
    assert report.method_name(base) == "lifted (planned teacher)"  # today's fine-tuning
    before = {**base, "transfer_lr": None, "transfer_adam_eps": None, "transfer_offline_ratio": None}
    assert report.method_name(before) == "lifted (planned teacher, lr 0.0005, Adam ε 1e-08, offline share 0)"
    # the offline half given through algo.offline_ratio is the same replay
    assert report.method_name({**before, "transfer_lr": 5e-5, "transfer_adam_eps": 1e-3,
                               "algo": {**base["algo"], "offline_ratio": 0.5}}) == "lifted (planned teacher)"
    rlpd = {**base, "distill": False, "algo": {**base["algo"], "offline_ratio": 0.5}}
    assert report.method_name(rlpd) == "no_distill (RLPD, offline share 0.5)"
    assert report.method_name({**rlpd, "algo": base["algo"]}) == "no_distill"
    dqfd = {**rlpd, "algo": {**rlpd["algo"], "demo_margin": 0.8, "demo_weight": 1.0,
                             "offline_episodes": "successful", "pretrain_updates": 5000}}
    assert report.method_name(dqfd) == ("no_distill (DQfD, margin 0.8, λ 1, offline share 0.5, successful episodes, "
                                        "5,000 pre-training updates)")
