"""Stance feet of every evaluated output: does any synthesized walk stand on tiptoe? (figures, not timings)

    .venv/bin/python bench/feet_outputs.py [--data ../shared/data] [--subjects bench/shared_subjects.csv]
                                           [--methods gaitweb,paper] [--kinds recorded,kinect-like] [-o result.json]
    .venv/bin/python bench/feet_outputs.py --from result.json      # tabulate a saved evaluation instead

Runs the leave-one-subject-out evaluation (``synthesis.evaluate.evaluate_synthesis``: for each query walk of
the subjects table, the database ``DATA/mocap`` without that person, queries as recorded and as a Kinect-like
capture written and read back) for the given methods, and reports per query kind and method the stance
feet of the outputs (``synthesis.evaluate.stance_feet``, kept in each case's details): the largest toe
pitch at the foot's flattest, how many feet stand above 35° (the issue's limit on the synthesis reference
skeleton, whose flat foot pitches 30°), the ankle heights, and the feet that never stand. Every foot above
the limit is listed. ``--from`` reads the result JSON of ``gaitweb evaluate synthesis`` (or of ``-o``).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from synthesis.database import GaitDatabase  # noqa: E402
from synthesis.evaluate import (  # noqa: E402
    default_methods,
    delivered_stance_feet,
    evaluate_synthesis,
    read_subjects,
)

LIMIT_DEG = 35.0


def run(data: Path, subjects_csv: Path, methods: list[str], kinds: list[str], output: Path | None) -> dict:
    """The evaluation's result as a dict (written to ``output`` when given), and how long it took."""
    started = time.perf_counter()
    database = GaitDatabase.open(data / "mocap")
    every = default_methods()
    result = evaluate_synthesis(database, read_subjects(subjects_csv, data), methods={m: every[m] for m in methods},
                                query_kinds=kinds, root=data, progress=False).as_dict()
    result["run"] = {"seconds": round(time.perf_counter() - started, 1)}
    if output is not None:
        output.write_text(json.dumps(result, indent=1, default=float))
    return result


def feet_table(result: dict) -> tuple[list[str], list[str]]:
    """Rows of the per kind × method table, and one line per foot above the limit."""
    groups: dict[tuple[str, str], list[tuple[str, str, dict | None]]] = {}
    failed: dict[tuple[str, str], int] = {}
    for case in result["cases"]:
        key = (case["query_kind"], case["method"])
        feet = delivered_stance_feet(case.get("details"))
        if case.get("failure") and not feet:
            failed[key] = failed.get(key, 0) + 1
        groups.setdefault(key, []).extend((case["query_file"], side, foot) for side, foot in feet)
    rows = ["| query | method | outputs (feet) | failed cases | largest stance toe pitch | feet above 35° | "
            "ankle above its floor | feet that never stand |", "|---|---|---|---|---|---|---|---|"]
    above = []
    for (kind, method), feet in groups.items():
        if not feet:  # the raw query: nothing delivered
            continue
        standing = [f for _, _, f in feet if f is not None]
        pitches = [f["toe_pitch_deg"] for f in standing] or [float("nan")]
        ankles = [f["ankle_cm"] for f in standing] or [float("nan")]
        over = [(q, s, f) for q, s, f in feet if f is not None and f["toe_pitch_deg"] > LIMIT_DEG]
        above += [f"{kind} {method} {q} {s}: {f['toe_pitch_deg']:.1f}°, ankle {f['ankle_cm']:.1f} cm" for q, s, f in over]
        rows.append(f"| {kind} | {method} | {len(feet) // 2} ({len(feet)}) | {failed.get((kind, method), 0)} | "
                    f"{max(pitches):.1f}° (min {min(pitches):.1f}°) | {len(over)} | "
                    f"{min(ankles):.1f}–{max(ankles):.1f} cm | {len(feet) - len(standing)} |")
    return rows, above


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    here = Path(__file__).resolve().parent
    parser.add_argument("--data", type=Path, default=here.parents[1] / "shared" / "data")
    parser.add_argument("--subjects", type=Path, default=here / "shared_subjects.csv")
    parser.add_argument("--methods", default="gaitweb,paper")
    parser.add_argument("--kinds", default="recorded,kinect-like")
    parser.add_argument("-o", "--output", type=Path, help="also write the evaluation's result JSON")
    parser.add_argument("--from", dest="saved", type=Path, help="tabulate a saved evaluation result instead")
    args = parser.parse_args()
    if args.saved:
        result = json.loads(args.saved.read_text())
    else:
        result = run(args.data, args.subjects, args.methods.split(","), args.kinds.split(","), args.output)
    rows, above = feet_table(result)
    print("\n".join(rows))
    print(f"\n{len(above)} feet above {LIMIT_DEG:.0f}°" + (":\n  " + "\n  ".join(above) if above else ""))
    if "run" in result:
        print(f"evaluation: {result['run'].get('seconds', '?')} s")


if __name__ == "__main__":
    main()
