"""Command-line commands of the motion wing (gathered into `gaitweb` by study/cli.py)."""

from __future__ import annotations

import click

commands: list[click.Command] = []
