"""A user's own environment through the env protocol: register_env, an env yaml's ``factory:``,
the gymnasium wrapper, and ``train.py --config-dir`` on an env the package does not know."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import uuid

import pytest
import torch
from torchrl.envs.utils import check_env_specs
from train_helpers import ROOT, SCRIPT

from torchrl_automaton.data import collect_dataset
from torchrl_automaton.envs import (
    ENV_NAMES,
    LabelledEnv,
    check_env_protocol,
    load_factory,
    make_env,
    register_env,
    registered_envs,
)
from torchrl_automaton.pipeline import build_surrogate
from torchrl_automaton.pipeline.config import check, register_factory
from torchrl_automaton.surrogate import SurrogateEnv

# The user's package: FrozenLake (4x4, not slippery) through the gymnasium wrapper, its goal and
# holes as events, the cell as position. Nothing in it is known to torchrl_automaton.
USER_MODULE = '''
import torch
from torchrl_automaton.envs import gym_labelled_env

SYMBOLS = torch.zeros(16, dtype=torch.long)
SYMBOLS[15], SYMBOLS[[5, 7, 11, 12]] = 1, 2


def make_frozen_lake(role, batch_size, seed):
    return gym_labelled_env("FrozenLake-v1", alphabet=("none", "goal", "hole"), is_slippery=False,
                            label=lambda obs: SYMBOLS[obs.argmax(-1)], success=lambda reward: reward > 0,
                            position=lambda obs: obs.argmax(-1), num_positions=16, batch_size=batch_size, seed=seed)


NOT_CALLABLE = 3


def make_broken(role, batch_size, seed):
    raise RuntimeError("no display to open")


def make_fixed_batch(role, batch_size, seed):
    return make_frozen_lake(role, [3], seed)  # ignores the batch it is asked for
'''

ENV_YAML = '''
name: {name}
factory: {module}:make_frozen_lake
surrogate_source: student_abstracted   # FrozenLake has no teacher map
teacher_frames: 2048
frames:
  qlearning: 2048
'''


@pytest.fixture(scope="module")
def user_package(tmp_path_factory):
    """A package on sys.path (and on the subprocesses' PYTHONPATH) with a unique module name."""
    root = tmp_path_factory.mktemp("user_pkg")
    module = f"user_envs_{uuid.uuid4().hex[:8]}"
    (root / f"{module}.py").write_text(textwrap.dedent(USER_MODULE))
    sys.path.insert(0, str(root))
    yield root, module
    sys.path.remove(str(root))


@pytest.fixture
def user_conf(user_package, tmp_path):
    """A ``--config-dir`` with ``env/my_env.yaml`` naming the user package's factory."""
    _, module = user_package
    conf = tmp_path / "my_conf"
    (conf / "env").mkdir(parents=True)
    (conf / "env" / "my_env.yaml").write_text(ENV_YAML.format(name="my_env", module=module))
    return conf


def _compose(conf, *overrides):
    from hydra import compose, initialize_config_dir

    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base="1.3"):
        return compose("train", overrides=[f"hydra.searchpath=[file://{conf}]", "env=my_env", *overrides])


@pytest.mark.parametrize("name", ENV_NAMES)
def test_every_domain_and_the_surrogate_satisfy_the_protocol(name):
    for role in ("student", "teacher"):
        env = make_env(name, role, batch_size=[2], seed=0)
        assert isinstance(env, LabelledEnv) and check_env_protocol(env) is env
    surrogate = build_surrogate(name, num_episodes=20, batch_size=[2], seed=0)
    assert isinstance(surrogate, SurrogateEnv) and isinstance(surrogate, LabelledEnv)
    check_env_protocol(surrogate, success=False)  # its episodes end by the DFA or the time limit only
    with pytest.raises(ValueError, match="lacks \\['success'\\]"):
        check_env_protocol(surrogate)


def _corridor(role, batch_size, seed, **kwargs):
    return make_env("dungeon_quest", "teacher", batch_size=batch_size, seed=seed, **kwargs)


def test_register_env_refuses_a_taken_name_a_non_callable_and_a_bad_name():
    register_env("corridor_test", _corridor)
    register_env("corridor_test", _corridor)  # the same registration again: nothing happens
    with pytest.raises(ValueError, match="'corridor_test' is already registered"):
        register_env("corridor_test", lambda role, batch_size, seed: None)
    with pytest.raises(ValueError, match="'officeworld' is already registered"):
        register_env("officeworld", _corridor)
    with pytest.raises(TypeError, match="factory of env 'x' must be callable"):
        register_env("x", "not a function")
    with pytest.raises(TypeError, match="env name must be a non-empty str"):
        register_env("", _corridor)
    with pytest.raises(ValueError, match="roles must name 'student'"):
        register_env("teacher_only", _corridor, roles=("teacher",))
    assert "corridor_test" in registered_envs() and "x" not in registered_envs()
    assert registered_envs()[:len(ENV_NAMES)] == ENV_NAMES


def test_make_env_builds_a_registered_env_and_checks_what_its_factory_returns():
    env = make_env("corridor_test", batch_size=[4], seed=0)
    assert isinstance(env, LabelledEnv) and env.grid_shape == (5, 5)
    with pytest.raises(ValueError, match="env 'corridor_test' has no teacher map"):
        make_env("corridor_test", role="teacher")
    register_env("returns_none", lambda role, batch_size, seed: None)
    with pytest.raises(TypeError, match="returned a NoneType, not a torchrl EnvBase"):
        make_env("returns_none")
    register_env("minimal_signature", lambda role, batch_size, seed: _corridor(role, batch_size, seed))
    with pytest.raises(TypeError, match=r"cannot take role and \['batch_size', 'seed', 'time_limit'\]"):
        make_env("minimal_signature", time_limit=5)


def test_bad_dotted_paths_name_env_factory(user_package):
    _, module = user_package
    with pytest.raises(ValueError, match=r"env.factory='no_such_package.mod:make': cannot import 'no_such_package"):
        register_factory("bad_env", "no_such_package.mod:make")
    with pytest.raises(ValueError, match=rf"env.factory='{module}:missing': module '{module}' has no 'missing'"):
        register_factory("bad_env", f"{module}:missing")
    with pytest.raises(ValueError, match=rf"env.factory='{module}:NOT_CALLABLE': .* type int, not a callable"):
        register_factory("bad_env", f"{module}:NOT_CALLABLE")
    with pytest.raises(ValueError, match="is not a dotted path"):
        load_factory("make_env")
    with pytest.raises(ValueError, match="env.name='officeworld' is already registered to another factory"):
        register_factory("officeworld", f"{module}:make_frozen_lake")
    assert "bad_env" not in registered_envs()


def test_a_yaml_factory_env_satisfies_the_protocol_and_feeds_collection_and_the_surrogate(user_package):
    _, module = user_package
    name = f"frozen_{module}"
    register_factory(name, f"{module}:make_frozen_lake")
    env = make_env(name, batch_size=[3], seed=0)
    assert isinstance(env, LabelledEnv)
    check_env_protocol(env)
    check_env_specs(env)
    assert env.alphabet == ("none", "goal", "hole") and env.time_limit == 100 and env.task_dfa() is None
    # A registered name collects like a built-in one (the novelty explorer: a discrete position).
    data = collect_dataset(name, num_episodes=60, batch_size=20, seed=0)
    assert data.num_episodes == 60 and int(data.episodes["explorer"].sum()) == 45
    assert set(data.steps["label"].unique().tolist()) <= {0, 1, 2}
    assert torch.equal(data.steps["next", "position"][data.steps["label"] == 1].unique(), torch.tensor([15]))
    surrogate = build_surrogate(name, dataset=data, batch_size=[2], seed=0)
    assert surrogate.num_states == 16 and surrogate.time_limit == 100
    with pytest.raises(ValueError, match="has no teacher map"):
        build_surrogate(name, "teacher_env", num_episodes=10)


def test_config_check_registers_the_yaml_factory_and_refuses_what_the_env_cannot_do(user_conf):
    cfg = _compose(user_conf, "algo=qlearning")
    check(cfg)
    assert "my_env" in registered_envs()
    for overrides, message in ((["env.surrogate_source=teacher_env"], "has none \\(its factory builds only"),
                               (["dfa_source=ground_truth", "distill=false"], "needs the env's task_dfa\\(\\)"),
                               (["algo=dqn", "+env.frames.dqn=1024"], "a dqn student's prior")):
        with pytest.raises(ValueError, match=message):
            check(_compose(user_conf, "algo=qlearning", *overrides))
    with pytest.raises(ValueError, match="env.factory='nowhere_pkg:make': cannot import"):
        check(_compose(user_conf, "algo=qlearning", "env.name=other_env", "env.factory=nowhere_pkg:make"))


def test_train_script_runs_a_user_env_from_a_config_dir(user_package, user_conf, tmp_path):
    root, module = user_package
    conf = user_conf
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(root), str(ROOT), os.environ.get("PYTHONPATH", "")]))
    result = subprocess.run(
        [sys.executable, str(SCRIPT), "--config-dir", str(conf), "env=my_env", "algo=qlearning",
         "dataset.episodes=200", "dataset.batch_size=32", "surrogate.episodes=50", "progress=false", "logger=none",
         f"hydra.run.dir={out}"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, f"{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["config"]["env"]["name"] == "my_env"
    assert summary["config"]["env"]["factory"] == f"{module}:make_frozen_lake"
    assert summary["dfa"]["true_states"] is None and summary["dfa"]["equivalent_to_truth"] is None
    assert summary["surrogate"]["states"] == 16
    student = summary["student"]
    assert student["frames"] >= 2048 and 0.0 <= student["success_rate"] <= 1.0
    # The teacher_env surrogate needs a teacher map that this env does not have: refused before any stage.
    refused = subprocess.run(
        [sys.executable, str(SCRIPT), "--config-dir", str(conf), "env=my_env", "algo=qlearning",
         "env.surrogate_source=teacher_env", f"hydra.run.dir={tmp_path / 'refused'}"],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=120)
    assert refused.returncode != 0 and "has none (its factory builds only the student)" in refused.stderr


STAGE_ALONE = '''
import sys
from hydra import compose, initialize_config_dir
from torchrl_automaton.pipeline import stages

with initialize_config_dir(config_dir=sys.argv[1], version_base="1.3"):
    cfg = compose("train", overrides=[f"hydra.searchpath=[file://{sys.argv[2]}]", "env=my_env", "algo=qlearning",
                                      "dataset.episodes=40", "dataset.batch_size=20", "progress=false"])
dataset = stages.collect(cfg)  # no pipeline.config.check before it
print("episodes", dataset.num_episodes, "states", stages.surrogate(cfg, dataset).model.num_states)
'''


def test_a_stage_called_alone_in_a_fresh_process_knows_the_yaml_factory_env(user_package, user_conf):
    root, _ = user_package
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(root), str(ROOT), os.environ.get("PYTHONPATH", "")]))
    result = subprocess.run([sys.executable, "-c", STAGE_ALONE, str(ROOT / "conf"), str(user_conf)],
                            cwd=ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "episodes 40 states 16" in result.stdout


def test_a_user_env_yaml_without_reward_or_teacher_frames_gets_the_grids_defaults_and_no_warning(
        user_package, tmp_path):
    import warnings

    _, module = user_package
    conf = tmp_path / "bare_conf"
    (conf / "env").mkdir(parents=True)
    (conf / "env" / "my_env.yaml").write_text(f"name: my_env\nfactory: {module}:make_frozen_lake\n"
                                              "surrogate_source: student_abstracted\nframes:\n  qlearning: 2048\n")
    cfg = _compose(conf, "algo=qlearning")
    grid = _compose(conf, "algo=qlearning", "env=officeworld")
    assert cfg.reward == grid.reward and cfg.reward.shaping_scale == 0.9
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the planned teacher's 20000 frames need not be batches of 64
        check(_compose(conf, "algo=qlearning", "dataset.batch_size=64"))
    with pytest.warns(UserWarning, match=r"teacher.total_frames \(env.teacher_frames\)=20000 is not a multiple"):
        check(_compose(conf, "algo=qlearning", "teacher_method=qlearning", "dataset.batch_size=64"))
    with pytest.warns(UserWarning, match="dataset.batch_size=1024 collects with as many copies of the gym env"):
        check(_compose(conf, "algo=qlearning"))


def _readme_recipe(tmp_path):
    """The README's "Bring your own environment" files, written as a reader would, and its command."""
    import re

    text = (ROOT / "README.md").read_text()
    module = re.search(r"```python\n(# my_envs\.py.*?)```", text, re.DOTALL).group(1)
    yaml = re.search(r"```yaml\n(# my_conf/env/(\w+)\.yaml.*?)```", text, re.DOTALL)
    command = re.search(r"```bash\n(PYTHONPATH=\. python experiments/train\.py --config-dir my_conf .*?)\n```",
                        text, re.DOTALL).group(1)
    (tmp_path / "my_envs.py").write_text(module)
    (tmp_path / "my_conf" / "env").mkdir(parents=True)
    (tmp_path / "my_conf" / "env" / f"{yaml.group(2)}.yaml").write_text(yaml.group(1))
    return command.split()[3:]  # the overrides after `python experiments/train.py`


def _run_recipe(tmp_path, *extra):
    overrides = _readme_recipe(tmp_path)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(tmp_path), str(ROOT), os.environ.get("PYTHONPATH", "")]))
    result = subprocess.run([sys.executable, str(SCRIPT), *overrides, f"hydra.run.dir={tmp_path / 'run'}",
                             "progress=false", *extra], cwd=tmp_path, env=env, capture_output=True, text=True,
                            timeout=900)
    assert result.returncode == 0, f"{result.stdout[-3000:]}\n{result.stderr[-3000:]}"
    return json.loads((tmp_path / "run" / "summary.json").read_text())


def test_the_readmes_own_env_recipe_runs_with_a_history_dependent_success(tmp_path):
    # the files and the command as written; smaller budgets keep the default suite short
    summary = _run_recipe(tmp_path, "dataset.episodes=300", "env.frames.qlearning=2048", "algo.eval_every=1024",
                          "logger=none")
    assert summary["config"]["env"]["name"] == "fuel_lake" and summary["surrogate"]["states"] == 16
    assert summary["dfa"]["states"] >= 3  # seed 0, 300 episodes: start, fuelled and the goal told apart
    assert 0.0 <= summary["student"]["success_rate"] <= 1.0


@pytest.mark.slow
def test_the_readmes_own_env_recipe_as_written_solves_the_task(tmp_path):
    summary = _run_recipe(tmp_path)
    assert summary["student"]["success_rate"] >= 0.9


def test_pipeline_compose_takes_a_users_config_dir_as_train_py_does(user_conf, tmp_path):
    from torchrl_automaton.pipeline import compose

    cfg = compose(["env=my_env", "algo=qlearning"], config_dir=user_conf)
    assert cfg == _compose(user_conf, "algo=qlearning")
    check(cfg)
    with pytest.raises(FileNotFoundError, match="has no train.yaml"):
        compose(["env=my_env"], conf_dir=tmp_path)
    with pytest.raises(FileNotFoundError, match="is not a directory"):
        compose(["env=my_env"], config_dir=tmp_path / "nowhere")
    with pytest.raises(TypeError, match="overrides must be a sequence"):
        compose("env=my_env")


def test_a_factory_that_ignores_batch_size_is_refused_when_the_env_is_built():
    register_env("corridor_test", _corridor)  # as the test above registers it: nothing happens if it did
    register_env("fixed_batch_test", lambda role, batch_size, seed: _corridor(role, [3], seed))
    with pytest.raises(ValueError, match=r"env 'fixed_batch_test' .* was asked for batch_size \[4\] and returned an "
                                         r"env of batch size \[3\]"):
        make_env("fixed_batch_test", batch_size=[4], seed=0)
    with pytest.raises(ValueError, match=r"asked for batch_size \[1\]"):
        make_env("fixed_batch_test")
    assert make_env("corridor_test", batch_size=5).batch_size == (5,)  # an int is [int]


@pytest.mark.parametrize("factory, kind, message", [
    ("make_broken", RuntimeError, r"RuntimeError: no display to open"),
    ("make_fixed_batch", ValueError, r"was asked for batch_size \[1\] and returned an env of batch size \[3\]"),
])
def test_a_user_factory_that_fails_is_named_by_env_factory_with_its_error_as_the_cause(user_conf, user_package,
                                                                                      factory, kind, message):
    _, module = user_package
    name = f"{factory}_env"
    cfg = _compose(user_conf, "algo=qlearning", f"env.name={name}", f"env.factory={module}:{factory}")
    with pytest.raises(kind, match=rf"env.factory='{module}:{factory}' \(env '{name}'\).*{message}") as info:
        check(cfg)
    assert info.value.__cause__ is not None
