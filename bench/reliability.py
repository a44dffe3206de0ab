"""``make reliability``: crash durability under load, fuzzing of every file reader, and the security (and, in
the full form, concurrency, schema-upgrade and backup) checks, with one line per figure and a verdict.

Printed: participants and answers under load, kills survived, answers lost (must be 0), duplicates (must be
0), fuzz cases tried per reader and failures (must be 0), every check with PASS/FAIL, and the figures of each
wapiti scan (what it reached, requests, findings, time; its report stays in ``--reports``). Exits 1 when
anything failed. Everything runs on 127.0.0.1 in temporary folders, bounded in time.

    .venv/bin/python -m bench.reliability            # full: 2–4 min on 2 cores, plus ~4.5 min of wapiti
    .venv/bin/python -m bench.reliability --short    # CI: 14 min on a busy shared 2-core machine
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ElementTree
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:0] = [str(ROOT / "tests"), str(ROOT)]

from reliability_support import MEMORY_LIMIT, READERS, crash_run, fuzz_reader  # noqa: E402

SECURITY_TESTS = ["tests/test_security_web.py", "tests/test_study_security.py"]
MORE_TESTS = ["tests/test_reliability_concurrency.py", "tests/test_migrations.py", "tests/test_backup.py"]
FORMS = {  # participants, kills, load seconds, fuzz cases per reader, fuzz seconds per reader, test files,
    # seconds per wapiti attack module
    "short": (12, 2, 12.0, 60, 8.0, SECURITY_TESTS, 6.0),
    "full": (40, 4, 45.0, 600, 45.0, SECURITY_TESTS + MORE_TESTS, 20.0),
}


def run_checks(files: list[str], scratch: Path, env: dict[str, str]) -> list[tuple[str, str, str]]:
    """Run pytest on ``files`` with ``env`` added to the environment; (file, check, PASS|FAIL|SKIP) per test,
    from its JUnit report."""
    report = scratch / "checks.xml"
    subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", f"--junitxml={report}", *files],
                   cwd=ROOT, capture_output=True, text=True, env={**os.environ, **env})
    if not report.is_file():
        return [(" ".join(files), "pytest did not run", "FAIL")]
    checks = []
    for case in ElementTree.parse(report).iter("testcase"):
        outcome = "FAIL" if case.find("failure") is not None or case.find("error") is not None else \
            "SKIP" if case.find("skipped") is not None else "PASS"
        name = case.get("name", "").removeprefix("test_").replace("_", " ")
        checks.append((case.get("classname", "").rsplit(".", 1)[-1], name, outcome))
    return checks


def print_scans(reports: Path) -> None:
    """One line per wapiti scan the checks ran (tests/scan_support.py wrote their figures)."""
    summaries = [json.loads(path.read_text()) for path in sorted(reports.glob("wapiti-*.summary.json"))]
    print(f"\nwapiti scans ({len(summaries)}) — modules {', '.join(summaries[0]['modules']) if summaries else '—'}; "
          f"reports in {reports}")
    print(f"  {'scan':12s} {'urls+forms':>10s} {'requests':>9s} {'2xx/3xx':>8s} {'4xx':>5s} {'5xx':>4s} "
          f"{'findings':>9s} {'seconds':>8s}")
    for scan in summaries:
        codes = {int(code): n for code, n in scan["statuses"].items()}
        print(f"  {scan['scan']:12s} {scan['urls_and_forms']:10d} {scan['requests']:9d} "
              f"{sum(n for c, n in codes.items() if c < 400):8d} {sum(n for c, n in codes.items() if 400 <= c < 500):5d} "
              f"{sum(n for c, n in codes.items() if c >= 500):4d} "
              f"{sum(len(v) for v in (scan['vulnerabilities'] | scan['anomalies']).values()):9d} {scan['seconds']:8.1f}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--short", action="store_true", help="the CI form (smaller budgets)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--reports", type=Path, default=ROOT / "bench" / "out" / "reliability",
                        help="folder for the attack tools' reports (kept)")
    args = parser.parse_args()
    form = "short" if args.short else "full"
    participants, kills, seconds, cases, fuzz_s, test_files, module_s = FORMS[form]
    began = time.monotonic()
    print(f"gaitweb reliability ({form}): 127.0.0.1 only, {os.cpu_count()} CPU cores")
    failed = False

    with tempfile.TemporaryDirectory(prefix="gaitweb-reliability-") as scratch_name:
        scratch = Path(scratch_name)
        crash = crash_run(participants, kills, seconds, scratch / "crash", seed=args.seed)
        crash_ok = (not crash["failures"] and crash["lost"] == 0 and crash["duplicates"] == 0
                    and crash["kills_survived"] == kills and crash["finished"] == participants
                    and not crash["cannot_resume"])
        failed |= not crash_ok
        print(f"\ncrash durability — gunicorn 2 workers, SQLite WAL, whole server SIGKILLed mid-load "
              f"({crash['seconds']} s)")
        print(f"  participants under load   {crash['participants']}")
        print(f"  answers acknowledged      {crash['answers_acknowledged']} (stored {crash['answers_stored']}, "
              f"client retries across kills {crash['retries']})")
        print(f"  acknowledged at each kill {crash['acknowledged_at_kills']}")
        print(f"  kills survived            {crash['kills_survived']}/{kills}")
        print(f"  answers lost              {crash['lost']} (must be 0){'  e.g. ' if crash['lost'] else ''}"
              f"{crash['lost_examples'] if crash['lost'] else ''}")
        print(f"  duplicates                {crash['duplicates']} (must be 0)")
        print(f"  participants finished     {crash['finished']}/{participants}; cannot resume: "
              f"{len(crash['cannot_resume'])}")
        for failure in crash["failures"]:
            print(f"  FAILURE {failure}")

        print(f"\nfuzzing — hypothesis mutations of real files, each reader in a child with "
              f"{MEMORY_LIMIT / 1024**3:.0f} GiB address space and a per-case timeout (up to {cases} cases / {fuzz_s:.0f} s per reader)")
        print(f"  {'reader':18s} {'tried':>6s} {'refused':>8s} {'accepted':>9s} {'slowest':>8s} {'failures':>9s}")
        with ThreadPoolExecutor(2) as pool:
            results = list(pool.map(lambda name: fuzz_reader(name, cases, fuzz_s, seed=args.seed), READERS))
        for r in results:
            failed |= bool(r["failures"])
            print(f"  {r['reader']:18s} {r['cases']:6d} {r['refused']:8d} {r['accepted']:9d} "
                  f"{r['max_case_s']:7.2f}s {len(r['failures']):9d}")
            for f in r["failures"][:3]:
                print(f"      FAILURE {f['error'][:160]} — case kept at {f['case']}")
        print(f"  total cases {sum(r['cases'] for r in results)}, failures {sum(len(r['failures']) for r in results)} "
              "(must be 0)")

        for old_report in args.reports.glob("wapiti-*.json"):  # the last run's reports
            old_report.unlink()
        checks = run_checks(test_files, scratch, {"GAITWEB_SCAN_REPORTS": str(args.reports),
                                                  "GAITWEB_WAPITI_MODULE_S": str(module_s)})
        print(f"\nchecks ({len(checks)}) — {', '.join(Path(f).stem for f in test_files)}")
        for source, name, outcome in checks:
            failed |= outcome == "FAIL"
            print(f"  {outcome:4s}  {name}  [{source}]")
        print_scans(args.reports)

    print(f"\n{'FAILED' if failed else 'PASSED'}: reliability ({form}) in {time.monotonic() - began:.0f} s")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
