"""Crash durability: simulated participants answer against gunicorn (2 workers, SQLite WAL) while the whole
server is SIGKILLed and restarted; every answer the server acknowledged is stored exactly once, and every
participant carries on and can resume (from their session and, on a fresh device, from their link)."""

from __future__ import annotations

import pytest
from reliability_support import crash_run


@pytest.mark.slow
def test_acknowledged_answers_survive_sigkill_of_the_server(tmp_path):
    result = crash_run(participants=6, kills=1, seconds=6.0, scratch=tmp_path, seed=3)
    assert result["failures"] == []
    assert result["kills"] == 1
    assert 0 < result["acknowledged_at_kills"][0] < result["answers_acknowledged"]  # the kill came mid-survey
    assert result["lost"] == 0, result["lost_examples"]
    assert result["duplicates"] == 0
    assert result["finished"] == 6  # everyone carried on to the end after the restart
    assert result["cannot_resume"] == []
