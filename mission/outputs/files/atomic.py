"""Atomic file writes: a temporary file in the target directory, renamed into place, so a failure leaves nothing
half-written."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from mavshared.errors import MissionError


def write_text_atomic(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same directory and ``os.replace``."""
    path = Path(path)
    if path.is_dir():
        raise MissionError(f"{path}: is a directory, expected a file name for --out")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    except OSError as exc:
        raise MissionError(f"{path}: cannot write ({exc.strerror or exc})") from None
    try:
        with os.fdopen(fd, "w", newline="", encoding="utf-8") as f:
            f.write(text)
        os.chmod(tmp, 0o644)  # mkstemp makes it private; exports are for the crew's tools
        os.replace(tmp, path)
    except OSError as exc:
        raise MissionError(f"{path}: cannot write ({exc.strerror or exc})") from None
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path
