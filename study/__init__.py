"""The study web app (Flask) and the `gaitweb` command."""
