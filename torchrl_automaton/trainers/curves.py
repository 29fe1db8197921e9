"""Learning-curve figures in the style of the paper: reward/episode, steps/episode, reward/step
and success rate against env frames, from :attr:`TrainResult.metrics` records. Used by
``experiments/train.py`` (one run) and ``experiments/report.py`` (a band across seeds)."""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence

from torchrl_automaton._atomic import savefig_atomic

__all__ = ["ROWS", "plot_bands", "plot_runs"]

#: (metric, axis label) of each row, top to bottom
ROWS: tuple[tuple[str, str], ...] = (
    ("reward_per_episode", "reward / episode"),
    ("steps_per_episode", "steps / episode"),
    ("reward_per_step", "reward / step"),
    ("success_rate", "success rate"),
)


def _pyplot():
    # Imported on first use, with a non-interactive backend: training never needs a display.
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _finish(fig, axes, path: str | os.PathLike, title: str, xlabel: str) -> None:
    """Label the :data:`ROWS` axes, write the PNG atomically and close the figure."""
    from matplotlib.ticker import FuncFormatter

    # 100k rather than 100000: six-digit frame counts run into each other on a 6-inch axis
    frames_in_k = FuncFormatter(lambda x, _: f"{x / 1e3:g}k" if abs(x) >= 1e3 else f"{x:g}")
    for ax, (_, name) in zip(axes, ROWS):
        ax.set_ylabel(name)
        ax.grid(alpha=0.3)
        ax.xaxis.set_major_formatter(frames_in_k)
    axes[-1].set_xlabel(xlabel)
    axes[0].set_title(title)
    # below the axes: a report's dozen methods would hide the curves and the title
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, fontsize=8, loc="upper center", bbox_to_anchor=(0.5, 0.0), ncol=2)
    savefig_atomic(fig, path, dpi=110)
    _pyplot().close(fig)


def plot_runs(curves: Mapping[str, Sequence[Mapping[str, float]]], path: str | os.PathLike, title: str) -> None:
    """One line per labelled run; each run is a list of evaluation records (``frames`` + :data:`ROWS`).

    Example:
        >>> import tempfile, os
        >>> records = [{"frames": 0, "success_rate": 0.0, "reward_per_episode": 0.0, "steps_per_episode": 50.0,
        ...             "reward_per_step": 0.0}, {"frames": 100, "success_rate": 1.0, "reward_per_episode": 1.0,
        ...             "steps_per_episode": 14.0, "reward_per_step": 0.07}]
        >>> path = os.path.join(tempfile.mkdtemp(), "curves.png")
        >>> plot_runs({"teacher": records}, path, "a run")
        >>> open(path, "rb").read(4)
        b'\x89PNG'
    """
    fig, axes = _pyplot().subplots(len(ROWS), 1, figsize=(6, 8))
    for label, records in curves.items():
        frames = [r["frames"] for r in records]
        for ax, (metric, _) in zip(axes, ROWS):
            ax.plot(frames, [r[metric] for r in records], marker=".", label=label)
    _finish(fig, axes, path, title, "env frames")


def _band_colours(count: int) -> list[tuple[float, float, float, float]]:
    """``count`` RGBA colours: tab20's ten dark shades, then its ten light ones, then again.

    The default cycle repeats after 10 methods, and tab20 in index order pairs two shades of
    one hue, which made unrelated neighbouring methods look alike.
    """
    palette = _pyplot().get_cmap("tab20")
    order = [*range(0, 20, 2), *range(1, 20, 2)]
    return [palette(order[index % 20]) for index in range(count)]


Band = tuple[Sequence[float], Sequence[float], Sequence[float], Sequence[float]]  # frames, centre, low, high


def plot_bands(bands: Mapping[str, Mapping[str, Band]], path: str | os.PathLike, title: str,
               xlabel: str = "env frames (student)") -> None:
    """One line and band per method: ``bands[method][metric] = (frames, centre, low, high)``."""
    fig, axes = _pyplot().subplots(len(ROWS), 1, figsize=(6, 8))
    colours = _band_colours(len(bands))
    for (label, metrics), colour in zip(bands.items(), colours):
        for ax, (metric, _) in zip(axes, ROWS):
            frames, centre, low, high = metrics[metric]
            ax.plot(frames, centre, label=label, color=colour)
            ax.fill_between(frames, low, high, color=colour, alpha=0.2)
    _finish(fig, axes, path, title, xlabel)
