"""The run config composed from Python as ``train.py``'s Hydra composes it (``compose``).

``conf/`` ships with the checkout (the layout's top level), not inside the wheel: from a
non-editable install, pass the checkout's ``conf`` as ``conf_dir``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from hydra import compose as hydra_compose
from hydra import initialize_config_dir

from torchrl_automaton.pipeline.config import Config

__all__ = ["CONF_DIR", "compose"]

CONF_DIR = Path(__file__).resolve().parents[2] / "conf"


def compose(overrides: Sequence[str] = (), config_dir: str | os.PathLike | None = None, *,
            conf_dir: str | os.PathLike = CONF_DIR) -> Config:
    """``train.yaml`` composed with ``overrides`` (``train.py``'s command-line arguments).

    ``config_dir`` is what ``train.py --config-dir`` takes: a folder of the user's groups
    (``env/my_env.yaml``, ...), searched before the package's. As with the script, run the
    result with :func:`torchrl_automaton.pipeline.run`, after ``torch.set_num_threads(1)`` on a
    small machine (the library never changes torch's threads itself).

    Example:
        >>> from torchrl_automaton.pipeline import compose
        >>> cfg = compose(["env=dungeon_quest", "algo=qlearning"])
        >>> cfg.env.name, cfg.algo.algo, cfg.reward.shaping_scale
        ('dungeon_quest', 'qlearning', 0.9)
    """
    if isinstance(overrides, str) or not all(isinstance(o, str) for o in overrides):
        raise TypeError(f"overrides must be a sequence of 'key=value' strings, got {overrides!r}")
    conf_dir = Path(conf_dir)
    if not (conf_dir / "train.yaml").is_file():
        raise FileNotFoundError(f"conf_dir={str(conf_dir)!r} has no train.yaml: conf/ ships with the checkout; pass "
                                "the checkout's conf folder")
    search = []
    if config_dir is not None:
        config_dir = Path(config_dir).resolve()
        if not config_dir.is_dir():
            raise FileNotFoundError(f"config_dir={str(config_dir)!r} is not a directory")
        search = [f"hydra.searchpath=[file://{config_dir}]"]
    with initialize_config_dir(config_dir=str(conf_dir.resolve()), version_base="1.3"):
        return hydra_compose("train", overrides=[*search, *overrides])
