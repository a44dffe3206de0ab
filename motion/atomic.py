"""Atomic file writes shared by every wing: write beside the target, rename only on success."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


@contextmanager
def atomic_path(path: str | os.PathLike, suffix: str | None = None) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` and rename it onto ``path`` only when the block finishes
    without error, so a failure or a kill never leaves a half-written file.

    The temporary file keeps ``path``'s extension (or ``suffix``), so writers that choose the format or
    compression by extension (ffmpeg, pandas, networkx) behave as for ``path`` itself.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=suffix or path.suffix, dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
