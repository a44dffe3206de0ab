"""The web-scanner harness of the security checks (``make reliability``): a study app served on 127.0.0.1
that counts the requests reaching it, and one offline wapiti scan of it with its report in a file.

wapiti is not in the test extras (its pins would downgrade Flask and SQLAlchemy in the project's
environment): ``make reliability`` installs it into its own virtual environment (``.venv-wapiti``);
``GAITWEB_WAPITI`` names another executable. ``GAITWEB_SCAN_REPORTS`` names the folder the reports go to
(``bench/reliability.py`` prints them); ``GAITWEB_WAPITI_MODULE_S`` bounds each attack module's time.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import threading
import time
from collections import Counter
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

from flask import Flask, template_rendered
from werkzeug.serving import WSGIRequestHandler, make_server

ROOT = Path(__file__).resolve().parents[1]
WAPITI = os.environ.get("GAITWEB_WAPITI") or shutil.which("wapiti") or str(ROOT / ".venv-wapiti" / "bin" / "wapiti")
# SQL injection (error and boolean based), reflected and stored XSS, path traversal, open redirect, CRLF.
WAPITI_MODULES = ("sql", "xss", "permanentxss", "file", "redirect", "crlf")
MODULE_S = float(os.environ.get("GAITWEB_WAPITI_MODULE_S") or 20)  # each attack module stops after this
SCAN_LIMIT_S = 600  # the whole scan is killed after this (it normally ends long before)
CRAWL_DEPTH, LINKS_PER_PAGE, FILES_PER_DIR = 5, 50, 50


class _Quiet(WSGIRequestHandler):
    def log_request(self, *args) -> None:  # the scan's thousands of requests stay out of the output
        pass


@dataclass
class Served:
    """A running app: its base URL and what reached it (status codes, CSRF refusals)."""

    base: str
    statuses: Counter = field(default_factory=Counter)
    csrf_refused: int = 0


@contextmanager
def served(app: Flask) -> Iterator[Served]:
    """Serve ``app`` on a free port of 127.0.0.1 in threads, counting every response's status and every
    request refused by the CSRF check (its error page), until the block ends."""
    statuses = Counter()

    def counting(environ, start_response):
        def start(status, headers, *rest):
            statuses[int(status.split()[0])] += 1
            return start_response(status, headers, *rest)
        return app(environ, start)

    server = make_server("127.0.0.1", 0, counting, threaded=True, request_handler=_Quiet)
    info = Served(f"http://127.0.0.1:{server.server_port}", statuses)

    def on_render(_sender, template, context, **_extra) -> None:
        if template.name == "csrf_error.html":
            info.csrf_refused += 1

    template_rendered.connect(on_render, app)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        yield info
    finally:
        server.shutdown()
        template_rendered.disconnect(on_render, app)


def reports_folder(default: Path) -> Path:
    """Where scan reports go: ``GAITWEB_SCAN_REPORTS`` (kept after the run), else ``default``."""
    folder = Path(os.environ.get("GAITWEB_SCAN_REPORTS") or default)
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def wapiti_scan(name: str, target: Served, start: str, starts: tuple[str, ...] = (), excludes: tuple[str, ...] = (),
                cookie: str | None = None, user_agent: str | None = None, reports: Path = Path("."),
                modules: tuple[str, ...] = WAPITI_MODULES) -> dict:
    """Crawl ``target`` from ``start`` (its folder is the scope) and the other ``starts``, then attack every
    URL and form found with ``modules``, offline (every endpoint wapiti could call out to points at the
    target itself, no bug reports). Writes wapiti's JSON report to ``reports/wapiti-NAME.json`` and the
    figures of the run to ``reports/wapiti-NAME.summary.json``; returns those figures."""
    report, state = reports / f"wapiti-{name}.json", reports / f"wapiti-{name}-state"
    shutil.rmtree(state, ignore_errors=True)
    command = [WAPITI, "--url", start, "--scope", "folder", "--module", ",".join(modules),
               "--flush-session", "--no-bugreport", "--verbose", "1", "--format", "json", "--output", str(report),
               "--store-session", str(state / "session"), "--store-config", str(state / "config"),
               "--endpoint", f"{target.base}/", "--dns-endpoint", "localhost",
               "--depth", str(CRAWL_DEPTH), "--max-links-per-page", str(LINKS_PER_PAGE),
               "--max-files-per-dir", str(FILES_PER_DIR), "--max-attack-time", str(MODULE_S),
               "--max-scan-time", str(SCAN_LIMIT_S - 60),
               "--skip", "csrf_token"]  # a mangled token only meets the CSRF check (tested on its own)
    for url in starts:
        command += ["--start", url]
    for url in excludes:
        command += ["--exclude", url]
    if cookie:
        command += ["--cookie-value", cookie]
    if user_agent:
        command += ["--user-agent", user_agent]
    before, refused_before, began = Counter(target.statuses), target.csrf_refused, time.monotonic()
    run = subprocess.run(command, capture_output=True, text=True, timeout=SCAN_LIMIT_S)
    seconds, statuses = time.monotonic() - began, target.statuses - before
    found = json.loads(report.read_text()) if report.is_file() else {}
    shutil.rmtree(state, ignore_errors=True)
    summary = {
        "scan": name, "start": start, "returncode": run.returncode, "seconds": round(seconds, 1),
        "modules": list(modules), "modules_run": [m for m in modules if f"Launching module {m}" in run.stdout],
        "urls_and_forms": found.get("infos", {}).get("crawled_pages_nbr", 0),
        "attacked": sorted({" ".join(line.split()[1:3]) for line in run.stdout.splitlines()
                            if line.startswith(("[+] GET ", "[+] POST "))}),
        "requests": sum(statuses.values()), "statuses": dict(sorted(statuses.items())),
        "csrf_refused": target.csrf_refused - refused_before,
        "vulnerabilities": {kind: items for kind, items in found.get("vulnerabilities", {}).items() if items},
        "anomalies": {kind: items for kind, items in found.get("anomalies", {}).items() if items},
        "report": str(report), "output_tail": run.stdout[-3000:] + run.stderr[-2000:],
    }
    (reports / f"wapiti-{name}.summary.json").write_text(json.dumps(summary, indent=1))
    return summary
