"""Pictures of the maps: RGB arrays (Pillow, which matplotlib already requires) and text.

``python -m torchrl_automaton.envs.render docs/img/maps`` writes one PNG per env and role.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Sequence

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from torchrl_automaton.envs.grid import GridLayout

__all__ = ["render_grid", "render_continuous", "save_map_pngs"]

CELL = 32  # pixels per grid cell
_PALETTE = {
    "key": (230, 190, 30), "chest": (150, 90, 40), "shield": (70, 130, 220), "dragon": (200, 40, 40),
    "wood": (120, 80, 30), "factory": (120, 120, 130), "home": (60, 170, 80), "iron": (170, 170, 190),
    "coffee": (110, 70, 40), "mail": (60, 120, 210), "office": (150, 80, 190), "plant": (40, 150, 50),
}
_MARKER = (235, 215, 150)
_FLOOR, _BLOCK, _WALL, _AGENT, _GRIDLINE = (245, 245, 240), (60, 60, 60), (20, 20, 20), (255, 120, 0), (215, 215, 210)
_MODES = ("rgb_array", "text")


def _font(size: int):
    try:
        return ImageFont.load_default(size=size)
    except TypeError:  # Pillow < 10.1 has a single fixed-size bitmap font
        return ImageFont.load_default()


def _check_mode(mode: str) -> None:
    if mode not in _MODES:
        raise ValueError(f"render mode must be one of {_MODES}, got {mode!r}")


def _color(name: str) -> tuple[int, int, int]:
    return _PALETTE.get(name, _MARKER)


def render_grid(layout: GridLayout, agent: tuple[int, int] | None = None, mode: str = "rgb_array"):
    """Draw a grid map; ``agent`` is a ``(row, col)`` drawn as an orange disc.

    Returns a uint8 ``[H*32, W*32, 3]`` array (``"rgb_array"``) or the map as text (``"text"``,
    the agent as ``A``).

    Example:
        >>> from torchrl_automaton.envs import dungeon_quest
        >>> from torchrl_automaton.envs.render import render_grid
        >>> render_grid(dungeon_quest.layout("teacher"), mode="rgb_array").shape
        (160, 160, 3)
        >>> print(render_grid(dungeon_quest.layout("teacher"), agent=(0, 0), mode="text"))
        A...K
        .#...
        S..C.
        ..#..
        ....D
    """
    _check_mode(mode)
    if mode == "text":
        return layout.to_text(agent)
    H, W = layout.height, layout.width
    img = Image.new("RGB", (W * CELL + 1, H * CELL + 1), _FLOOR)
    draw = ImageDraw.Draw(img)
    font = _font(CELL // 2)
    for r in range(H):
        for c in range(W):
            box = (c * CELL, r * CELL, (c + 1) * CELL, (r + 1) * CELL)
            if (r, c) in layout.blocked:
                draw.rectangle(box, fill=_BLOCK)
            elif (r, c) in layout.symbols:
                draw.rectangle(box, fill=_color(layout.symbols[(r, c)]), outline=_GRIDLINE)
                draw.text((box[0] + CELL / 2, box[1] + CELL / 2), layout.glyphs[(r, c)], fill=(255, 255, 255),
                          font=font, anchor="mm")
            else:
                draw.rectangle(box, outline=_GRIDLINE)
    for r, c, a in layout.walls:
        if a == 3:  # wall on the right of (r, c)
            draw.line([((c + 1) * CELL, r * CELL), ((c + 1) * CELL, (r + 1) * CELL)], fill=_WALL, width=3)
        elif a == 1:  # wall below (r, c)
            draw.line([(c * CELL, (r + 1) * CELL), ((c + 1) * CELL, (r + 1) * CELL)], fill=_WALL, width=3)
    draw.rectangle((0, 0, W * CELL, H * CELL), outline=_WALL, width=2)
    if agent is not None:
        r, c = agent
        pad = CELL // 5
        draw.ellipse((c * CELL + pad, r * CELL + pad, (c + 1) * CELL - pad, (r + 1) * CELL - pad), fill=_AGENT,
                     outline=_WALL)
    return np.asarray(img, dtype=np.uint8)[: H * CELL, : W * CELL].copy()


def render_continuous(dynamics, alphabet: Sequence[str], agent: tuple[float, float] | None = None,
                      mode: str = "rgb_array"):
    """Draw the continuous plane (``y`` up); ``agent`` is an ``(x, y)`` position.

    Returns a uint8 ``[320, 320, 3]`` array, or for ``"text"`` a 10×10 raster of the item
    initials (upper case) and the agent (``A``).

    Example:
        >>> from torchrl_automaton.envs import make_env
        >>> env = make_env("dungeon_quest_continuous")
        >>> env.render(mode="rgb_array").shape
        (320, 320, 3)
    """
    _check_mode(mode)
    from torchrl_automaton.envs.continuous import EXTENT, RADIUS

    centers = dynamics.centers.cpu().tolist()
    names = [alphabet[s] for s in dynamics.symbols.cpu().tolist()]
    if mode == "text":
        n = int(EXTENT)
        raster = [["." for _ in range(n)] for _ in range(n)]
        for (x, y), name in zip(centers, names, strict=True):
            raster[min(n - 1, int(EXTENT - y))][min(n - 1, int(x))] = name[0].upper()
        if agent is not None:
            x, y = agent
            raster[min(n - 1, int(EXTENT - y))][min(n - 1, int(x))] = "A"
        return "\n".join("".join(row) for row in raster)
    scale = CELL
    size = int(EXTENT * scale)
    img = Image.new("RGB", (size + 1, size + 1), _FLOOR)
    draw = ImageDraw.Draw(img)
    font = _font(CELL // 2)
    to_px = lambda x, y: (x * scale, (EXTENT - y) * scale)  # noqa: E731
    for (x, y), name in zip(centers, names, strict=True):
        px, py = to_px(x, y)
        draw.ellipse((px - RADIUS * scale, py - RADIUS * scale, px + RADIUS * scale, py + RADIUS * scale),
                     fill=_color(name))
        draw.text((px, py), name[0].upper(), fill=(255, 255, 255), font=font, anchor="mm")
    draw.rectangle((0, 0, size, size), outline=_WALL, width=2)
    if agent is not None:
        px, py = to_px(*agent)
        draw.ellipse((px - 6, py - 6, px + 6, py + 6), fill=_AGENT, outline=_WALL)
    return np.asarray(img, dtype=np.uint8)[:size, :size].copy()


def save_map_pngs(directory: str | Path) -> list[Path]:
    """Write ``<name>_<role>.png`` for every env and role (continuous: student only, its
    teacher is the Dungeon Quest teacher); returns the paths.

    Example:
        >>> import tempfile
        >>> from torchrl_automaton.envs.render import save_map_pngs
        >>> len(save_map_pngs(tempfile.mkdtemp()))
        9
    """
    from torchrl_automaton.envs.registry import ENV_NAMES, make_env

    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    paths = []
    for name in ENV_NAMES:
        for role in ("student", "teacher"):
            if name == "dungeon_quest_continuous" and role == "teacher":
                continue
            env = make_env(name, role=role)
            path = directory / f"{name}_{role}.png"
            Image.fromarray(env.render(mode="rgb_array")).save(path)
            paths.append(path)
    return paths


if __name__ == "__main__":
    for p in save_map_pngs(sys.argv[1] if len(sys.argv) > 1 else "docs/img/maps"):
        print(p)
