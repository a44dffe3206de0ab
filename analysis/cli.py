"""Command-line commands of the analysis wing (gathered into `gaitweb` by study/cli.py)."""

from __future__ import annotations

import click

commands: list[click.Command] = []
