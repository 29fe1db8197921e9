"""The whole composed config is validated before the first stage: every bad value is refused
with a message that names the option, and nothing the schema does not know is stored."""

from __future__ import annotations

import pytest
from omegaconf import OmegaConf
from test_transforms import loiter_rewards
from train_helpers import ROOT, TINY, compose, run

from torchrl_automaton.envs import make_env
from torchrl_automaton.pipeline.config import check, sample_rho
from torchrl_automaton.transforms import ProductReward


@pytest.mark.parametrize("overrides, message", [
    (("distill_rho=2",), "distill_rho must be a finite number in"),
    (("distill_rho=-1",), "distill_rho"),
    (("distill_rho=nan",), "distill_rho"),
    (("reward.step_cost=nan",), "reward.step_cost must be a finite number"),
    (("reward.shaping_scale=0",), "reward.shaping_scale must be > 0"),
    (("reward.shaping_scale=-0.5",), "reward.shaping_scale"),
    (("algo.q_init=nan",), "algo.q_init must be finite"),
    (("algo.q_init=inf",), "algo.q_init must be finite"),
    (("teacher.lr=inf",), "teacher.lr must be finite"),
    # named as itself, not through the transfer_epsilon that defaults to it
    (("algo.eps_end=-0.1",), r"algo.eps_end must lie in \[0, 1\], got -0.1"),
    # one batched env of 10⁸ rows was an 8 GB allocation after collection
    (("algo.eval_episodes=100000000",), "algo.eval_episodes must be at most MAX_ENV_ROWS=65,536"),
    (("teacher.eval_episodes=100000000",), "teacher.eval_episodes must be at most"),
    (("algo.num_envs=131072", "algo.frames_per_batch=131072"), "algo.num_envs must be at most"),
    # φ_s that collapses the 10×10 grid into one abstract state, or does not fit it
    (("env.factor=10",), r"env.factor=10 maps every state of 'dungeon_quest' to one abstract state"),
    (("env.factor=20",), r"env.factor=20 does not fit the 10×10 grid of 'dungeon_quest'"),
    (("teacher.algo=dqn",), "teacher.algo must be 'qlearning'"),
    (("transfer_random_frames=-1",), "transfer_random_frames must be null or an int >= 0"),
    (("seed=-1",), "seed must be an int >= 0"),
    (("seed=4294967296",), "seed must be at most"),
    (("dataset.episodes=-1",), "dataset.episodes must be an int >= 0"),
    (("dataset.episodes=0",), "dataset.episodes=0: only loop=rounds distill=false"),
    (("dataset.episodes=0", "loop=rounds", "algo=qlearning"), "dataset.episodes=0: only loop=rounds distill=false"),
    (("dataset.epsilon=1.5",), "dataset.epsilon"),
    (("surrogate.alpha=-0.5",), "surrogate.alpha"),
    (("surrogate.support=some",), "surrogate.support must be one of"),
    (("automaton.learner=lstar",), "automaton.learner must be one of"),
    (("env.surrogate_source=elsewhere",), "env.surrogate_source must be one of"),
    (("env.time_limit=0",), "env.time_limit must be an int >= 1"),
    (("env.grid_shape=[5]",), "env.grid_shape must be two cell counts"),
    (("+foo=1",), r"unknown config keys \['foo'\]"),
    (("+env.bar=2",), r"unknown config keys \['env.bar'\]"),
    (("+algo.zzz=2",), r"unknown config keys \['algo.zzz'\]"),
    (("+env.frames.ppo=5",), r"unknown config keys \['env.frames.ppo'\]"),
])
def test_bad_values_are_refused_naming_the_option(overrides, message):
    cfg = compose(*TINY, *overrides)
    with pytest.raises(ValueError, match=message):
        check(cfg)


def test_env_name_must_match_the_env_group():
    cfg = compose("env=dungeon_quest", "env.name=officeworld")
    with pytest.raises(ValueError, match="env.name='officeworld' does not match env='dungeon_quest'"):
        check(cfg, env_group="dungeon_quest")
    check(compose("env=officeworld"), env_group="officeworld")


@pytest.mark.parametrize("env, override, message", [
    ("dungeon_quest", "env.grid_shape=[3,3]", "env.grid_shape discretizes a continuous env"),
    ("dungeon_quest_continuous", "env.factor=3", "env.factor coarsens a grid"),
])
def test_an_abstraction_option_the_env_ignores_is_refused(env, override, message):
    cfg = compose(f"env={env}", override)
    with pytest.raises(ValueError, match=message):
        check(cfg, env_group=env, overrides=[override])
    check(cfg, env_group=env)  # the same values left at the env's defaults pass


@pytest.mark.parametrize("overrides", [("distill=false",), ("transfer=advice",),
                                       ("transfer=paper", "distill_init=false")])
def test_random_frames_for_a_start_from_the_teacher_are_refused_without_one(overrides):
    given = "transfer_random_frames=0"
    cfg = compose("env=dungeon_quest_continuous", "algo=td3", *overrides, given)
    with pytest.raises(ValueError, match="transfer_random_frames sets the random frames of a student that starts"):
        check(cfg, overrides=[*overrides, given])
    check(cfg, overrides=list(overrides))  # the env_algo file's value, not the user's, passes
    check(compose("env=dungeon_quest_continuous", "algo=td3", given), overrides=[given])  # lifted: a start


def test_a_budget_the_collector_rounds_up_is_stated():
    cfg = compose(*TINY, "env.frames.qlearning=2000")
    with pytest.warns(UserWarning, match="algo.total_frames=2000 is not a multiple of algo.frames_per_batch=64: "
                                         "the collector runs 2048 frames"):
        check(cfg)


def test_the_command_line_is_checked_before_any_stage(tmp_path):
    result = run(*TINY, "env.name=officeworld", f"hydra.run.dir={tmp_path}", check=False)
    assert result.returncode != 0 and "does not match env='dungeon_quest'" in result.stderr
    result = run(*TINY, "env.grid_shape=[3,3]", "distill_rho=nan", f"hydra.run.dir={tmp_path}", check=False)
    assert result.returncode != 0 and "distill_rho" in result.stderr
    assert "[collect]" not in result.stdout and not (tmp_path / "dataset").exists()


@pytest.mark.parametrize("overrides, message", [
    (("transfer=distil",), "transfer must be one of"),
    (("student_reward=shaped",), "student_reward must be one of"),
    (("transfer_epsilon=1.5",), "transfer_epsilon must be null or a number in"),
    (("transfer=lifted", "env.surrogate_source=teacher_env"), "transfer='lifted' maps student states"),
    (("transfer=advice", "env.surrogate_source=teacher_env"), "transfer='advice' maps student states"),
    (("transfer=paper", "baseline=crm"), "with baseline=crm use transfer=lifted or transfer=advice"),
    (("transfer=lifted", "baseline=qas"), "baseline='qas' needs distill=false"),
    (("student_reward=env", "baseline=crm", "distill=false"), "student_reward=env is the automaton student's"),
    (("student_reward=env", "transfer=advice"), "use it with transfer=paper"),
])
def test_bad_transfer_settings_are_refused(overrides, message):
    cfg = compose(*TINY, *overrides)
    with pytest.raises(ValueError, match=message):
        check(cfg, overrides=list(overrides))


@pytest.mark.parametrize("env", ["officeworld", "blind_craftsman", "building_bridge", "dungeon_quest"])
def test_a_state_level_transfer_gets_the_student_abstracted_surrogate(env):
    own = compose(f"env={env}", "transfer=paper").env.surrogate_source
    assert own == ("student_abstracted" if env == "dungeon_quest" else "teacher_env")
    for transfer in ("lifted", "advice"):
        cfg = compose(f"env={env}", f"transfer={transfer}")
        assert cfg.env.surrogate_source == "student_abstracted"
        check(cfg, overrides=[f"transfer={transfer}"])
    # an explicit choice wins over the transfer's, and a teacher map is refused for φ_s
    cfg = compose(f"env={env}", "transfer=lifted", "env.surrogate_source=teacher_env")
    with pytest.raises(ValueError, match="needs env.surrogate_source=student_abstracted"):
        check(cfg, overrides=["transfer=lifted", "env.surrogate_source=teacher_env"])


@pytest.mark.parametrize("option", ["distill_rho=0.5", "distill_init=false"])
def test_paper_options_are_refused_with_another_transfer(option):
    cfg = compose(*TINY, "transfer=lifted", option)
    with pytest.raises(ValueError, match="configure transfer=paper"):
        check(cfg, overrides=["transfer=lifted", option])
    check(compose(*TINY, "transfer=paper", option), overrides=["transfer=paper", option])


@pytest.mark.parametrize("overrides", [("transfer=lifted", "baseline=crm"), ("transfer=advice", "baseline=crm"),
                                       ("transfer=paper", "student_reward=env"), ("transfer_epsilon=0.3",)])
def test_the_transfer_combinations_that_exist_pass(overrides):
    cfg = compose(*TINY, *overrides)
    check(cfg, overrides=list(overrides))


def test_a_per_visit_rho_is_converted_to_the_estimators_per_sample_rho():
    cfg = compose("env=officeworld", "algo=dqn")
    student = OmegaConf.to_object(cfg.algo)
    per_frame = student.utd * student.batch_size / student.frames_per_batch
    assert per_frame == 8  # the DQN config: 4 steps of 128 samples per 64 frames
    assert sample_rho(0.99, "sample", student) == 0.99
    assert sample_rho(0.99, "visit", student) ** 8 == pytest.approx(0.99)
    tabular = OmegaConf.to_object(compose(*TINY).algo)
    assert sample_rho(0.9, "visit", tabular) == pytest.approx(0.9)  # one update per frame
    with pytest.raises(ValueError, match="distill_rho_per must be one of"):
        check(compose(*TINY, "distill_rho_per=step"))


@pytest.mark.parametrize("env", ["dungeon_quest", "officeworld", "blind_craftsman", "building_bridge"])
@pytest.mark.parametrize("algo", ["qlearning", "dqn"])
def test_the_grid_configs_product_reward_has_no_wandering_equilibrium(env, algo):
    # every non-terminal step that stays in ω costs, and less than entering a dead state would
    # over the rest of an episode (docs/training.md, "The wandering equilibrium")
    cfg = compose(f"env={env}", f"algo={algo}")
    gamma = cfg.algo.gamma
    reward = ProductReward(make_env(env).task_dfa(), gamma, step_cost=cfg.reward.step_cost, shaping=cfg.reward.shaping,
                           shaping_scale=cfg.reward.shaping_scale)
    loiter = loiter_rewards(reward).double()
    assert loiter.numel() > 0 and (loiter < -1e-6).all() and (loiter / (1 - gamma) > -1).all()


def test_a_state_abstraction_into_one_cell_is_refused_on_the_plane_and_not_without_a_teacher():
    cfg = compose("env=dungeon_quest_continuous", "algo=td3", "env.grid_shape=[1,1]")
    with pytest.raises(ValueError, match=r"env.grid_shape=\[1, 1\] maps every state"):
        check(cfg)
    check(compose(*TINY, "env.factor=5"))  # 2×2 cells: coarse, but a surrogate
    check(compose(*TINY, "env.factor=20", "distill=false"))  # no surrogate reads φ_s


@pytest.mark.parametrize("overrides, message", [
    (("distill=false", "teacher_path=/runs/a/teacher.pt"),
     r"teacher_path='/runs/a/teacher.pt' is given, but distill=false trains no teacher"),
    (("dfa_source=ground_truth", "dfa_path=/runs/a/dfa.json"),
     r"dfa_path='/runs/a/dfa.json' is given, but dfa_source=ground_truth uses the env's true DFA"),
    (("distill=false", "baseline=qas", "dfa_path=/runs/a/dfa.json"), r"dfa_path=.* but baseline=qas uses no automaton"),
    (("distill=false", "baseline=no_automaton", "dataset_path=/runs/a/dataset"),
     r"dataset_path=.* but with baseline=no_automaton, dfa_source=learned, distill=False .* no stage reads"),
])
def test_a_given_artifact_the_method_never_reads_is_refused_as_a_contradiction(overrides, message):
    cfg = compose(*TINY, *overrides)
    with pytest.raises(ValueError, match=message):
        check(cfg)
    # stop_after only pauses a run (a resume goes on with the same inputs): not a contradiction
    check(compose(*TINY, "stop_after=collect", "teacher_path=/runs/a/teacher.pt", "dfa_path=/runs/a/dfa.json"))


@pytest.mark.parametrize("env", sorted(p.stem for p in (ROOT / "conf" / "env").glob("*.yaml")))
@pytest.mark.parametrize("algo", sorted(p.stem for p in (ROOT / "conf" / "algo").glob("*.yaml")))
def test_every_shipped_env_and_algo_passes_the_checks(env, algo):
    # what the conf groups ship, with and without a teacher, stays valid as the checks grow
    check(compose(f"env={env}", f"algo={algo}"))
    check(compose(f"env={env}", f"algo={algo}", "distill=false"))


def test_an_actor_anchor_without_a_start_from_the_teacher_is_refused():
    with pytest.raises(ValueError, match=r"algo.actor_anchor=1.0 holds the actor near its start from the teacher"):
        check(compose("env=dungeon_quest_continuous", "algo=td3", "distill=false", "algo.actor_anchor=1.0"))
    check(compose("env=dungeon_quest_continuous", "algo=td3", "algo.actor_anchor=1.0"))  # lifted: a start
