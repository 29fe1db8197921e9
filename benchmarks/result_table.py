"""Where a benchmark's table goes: the markdown beside the JSON of the rows it was made from."""

from __future__ import annotations

import json
from pathlib import Path

from torchrl_automaton._atomic import write_atomic


def write_table(path: Path, text: str, results) -> None:
    """``text`` to ``path`` and ``results`` to its ``.json`` sibling, each written atomically."""
    path.parent.mkdir(parents=True, exist_ok=True)
    write_atomic(path, text.encode())
    write_atomic(path.with_suffix(".json"), json.dumps(results, indent=1).encode())
