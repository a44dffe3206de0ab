"""The ``gaitweb`` command: gathers each wing's click commands into one group, loaded lazily.

Every wing's ``cli.py`` exposes ``commands``, a list of click commands or groups. Importing every wing up
front costs seconds (Flask, Alembic, matplotlib, networkx…) that ``gaitweb motion info`` never uses, so the
group imports a wing only when one of its commands runs (click's documented lazy-loading pattern). The
one-line summaries of ``gaitweb --help`` come from ``COMMANDS`` below; a test checks them against the
commands' own.

A ``GaitwebError`` (a user's mistake) is printed on one line and the command exits 2, and so is a click
usage error (with a pointer to ``--help``); anything else is a bug.
"""

from __future__ import annotations

import importlib
import sys

import click

from motion.errors import GaitwebError

# command name → (module whose ``commands`` holds it, its summary for ``gaitweb --help``: the words of its
# help text with parenthesised asides and trailing detail left out; tests/test_cli_shell.py checks each)
COMMANDS: dict[str, tuple[str, str]] = {
    "analyze": ("analysis.cli", "Analyse responses CSV(s) or exported gait-web file(s) INPUTS into a report."),
    "capture": ("renderer.cli", "Capture the gait of the person walking in VIDEO."),
    "crowd": ("synthesis.cli", "N distinct walkers from a database."),
    "evaluate": ("synthesis.evaluate_cli", "Honest evaluations: held-out people, targets that are never the input."),
    "demo": ("study.demo", "A study of procedural walkers: stimuli, admin account, participant links, and the server."),
    "family": ("synthesis.cli", "A family of visibly different gaits, all near the capture QUERY."),
    "features": ("analysis.cli", "The gait descriptor of each motion FILE."),
    "models": ("analysis.cli", "Trained similarity models."),
    "motion": ("motion.cli", "Motion files: inspect, convert, generate procedural walkers."),
    "render": ("renderer.cli", "Render avatars walking: single clips, side-by-side pairs, all stimuli of a study."),
    "serve": ("study.commands", "Development server on 127.0.0.1."),
    "simulate": ("analysis.cli", "Simulated participants: studies and power analysis."),
    "study": ("study.commands", "Run a perceptual study: accounts, participants, walks, stimuli, invitations, exports."),
    "synthesize": ("synthesis.cli", "A personalized gait for the capture QUERY."),
    "train": ("analysis.cli", "Train the similar/dissimilar pair classifier."),
    "web": ("analysis.cli", "The gait-web: export, inspect and draw."),
    "worker": ("study.commands", "Run the study app's background jobs (stimuli and walk previews) in this process."),
}


def load_command(name: str) -> click.Command:
    """Import the wing that defines ``name`` and return that command."""
    module = importlib.import_module(COMMANDS[name][0])
    for command in module.commands:
        if command.name == name:
            return command
    raise LookupError(f"{COMMANDS[name][0]} defines no command {name!r}")


class LazyGroup(click.Group):
    """A click group whose subcommands are imported on first use; ``--help`` imports none of them."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(COMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        return load_command(cmd_name) if cmd_name in COMMANDS else None

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        with formatter.section("Commands"):
            formatter.write_dl([(name, COMMANDS[name][1]) for name in self.list_commands(ctx)])


@click.group(cls=LazyGroup, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="gaitweb")
def gaitweb() -> None:
    """gaitweb: perceptual studies of walking and personalized gait synthesis."""


def _usage_line(err: click.UsageError) -> str:
    """A click usage error as one line: the message and where to read the usage."""
    command = err.ctx.command_path if err.ctx is not None else "gaitweb"
    return f"gaitweb: error: {err.format_message()} (see '{command} --help')"


def main(argv: list[str] | None = None) -> None:
    """Entry point: run the group, turning user errors into one line on stderr and exit code 2."""
    try:
        gaitweb.main(args=argv, prog_name="gaitweb", standalone_mode=False)
    except GaitwebError as err:
        click.echo(f"gaitweb: error: {err}", err=True)
        sys.exit(2)
    except click.exceptions.Abort:
        click.echo("Aborted.", err=True)
        sys.exit(1)
    except click.UsageError as err:
        click.echo(_usage_line(err), err=True)
        sys.exit(err.exit_code)
    except click.ClickException as err:
        click.echo(f"gaitweb: error: {err.format_message()}", err=True)
        sys.exit(err.exit_code)
    except click.exceptions.Exit as err:
        sys.exit(err.exit_code)
