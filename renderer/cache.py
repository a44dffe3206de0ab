"""Content-addressed clip cache: every video is named by the sha256 of what determines its pixels
(motion content hash, avatar hash, render settings, renderer version), so a study renders only what is
missing and any number of processes or cluster nodes can share one folder (writes are atomic renames).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

RENDERER_VERSION = "1"


def content_key(kind: str, **parts) -> str:
    """sha256 of a canonical JSON document of ``parts`` plus the kind and renderer version."""
    document = json.dumps({"kind": kind, "renderer": RENDERER_VERSION, **parts}, sort_keys=True, default=str)
    return hashlib.sha256(document.encode()).hexdigest()


class ClipCache:
    """Folder of ``<k[:2]>/<key>.mp4`` videos with ``<key>.png`` posters beside them."""

    def __init__(self, root: str | os.PathLike):
        self.root = Path(root)

    def video(self, key: str) -> Path:
        return self.root / key[:2] / f"{key}.mp4"

    def poster(self, key: str) -> Path:
        return self.root / key[:2] / f"{key}.png"

    def has(self, key: str) -> bool:
        """A video counts only with its poster (the poster is written first, the video renamed in last)."""
        return self.video(key).is_file() and self.poster(key).is_file()

    def __repr__(self) -> str:
        return f"ClipCache({str(self.root)!r})"
