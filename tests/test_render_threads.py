"""One process, several threads: a render job in a worker thread, then the main thread renders too (the
demo and the study app's background jobs do exactly this)."""

from __future__ import annotations

import threading

import numpy as np

from motion.walker import generate_walker
from renderer.avatar import default_avatar
from renderer.clips import render_clip
from renderer.scene import RenderSettings
from renderer.video import read_frames


def test_threads_take_turns_with_the_gl_context(tmp_path):
    motion = generate_walker(5, duration_s=1.0, fps=30.0)
    avatar = default_avatar({})
    settings = RenderSettings(width=160, height=96)
    errors: list[BaseException] = []

    def in_worker():
        try:
            render_clip(motion, avatar, tmp_path / "worker.mp4", settings, poster=None)
        except BaseException as err:  # noqa: BLE001 — handed to the main thread's assertion
            errors.append(err)

    worker = threading.Thread(target=in_worker)
    worker.start()
    worker.join()
    assert not errors, errors
    render_clip(motion, avatar, tmp_path / "main.mp4", settings, poster=None)
    a, b = read_frames(tmp_path / "worker.mp4"), read_frames(tmp_path / "main.mp4")
    assert len(a) == len(b) > 10
    assert np.abs(a.astype(int) - b.astype(int)).mean() < 1.0   # the same motion renders the same
