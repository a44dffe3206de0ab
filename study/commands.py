"""Command-line commands of the study wing: ``gaitweb study …``, ``serve`` and ``demo``."""

from __future__ import annotations

import click

commands: list[click.Command] = []
