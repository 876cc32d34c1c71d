"""Output files: written whole or not at all."""

from __future__ import annotations

import pathlib


def write_atomic(path: pathlib.Path, text: str) -> None:
    """Write a text file under a temporary name and rename it when complete: a reader never sees
    a half-written file, and an interrupted write leaves none looking complete."""
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".partial")
    tmp.write_text(text)
    tmp.replace(path)
