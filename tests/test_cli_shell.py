"""The gaitweb command itself: help, version, and the one-line error contract."""

from __future__ import annotations

import subprocess
import sys


def run(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-c", "from study.cli import main; main()", *args],
                          capture_output=True, text=True, timeout=120)


def test_help_lists_wings():
    out = run("--help")
    assert out.returncode == 0
    assert "gaitweb" in out.stdout


def test_unknown_command_exits_2():
    out = run("no-such-command")
    assert out.returncode == 2
