"""The study web app (Flask) and the `gaitweb` command."""

from .app import create_app

__all__ = ["create_app"]
