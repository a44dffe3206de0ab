"""The study report: `gaitweb analyze` writes report.html, summary.json, CSV tables and figures.

Everything is computed before the first file is written, and the files are written into a temporary
folder beside the output and then moved in, so a failure leaves no half-written report.
"""

from __future__ import annotations

import base64
import html
import io
import json
import math
import os
import shutil
import tempfile
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

import pandas as pd
from matplotlib.figure import Figure

from .gaitweb import GaitWeb
from .plots import gaitweb_figure, likert_figure, save_figure
from .recode import QUESTIONS, LabelRule
from .stats import Analysis, analyze, plain_summary

DEFAULT_RULE = LabelRule()


def gaitweb_version() -> str:
    try:
        return version("gaitweb")
    except PackageNotFoundError:
        return "unknown"


def json_safe(value: object) -> object:
    """Nested data with NaN/inf as None and numpy scalars as Python numbers (strict JSON)."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_safe(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, str):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


@dataclass
class Report:
    """What `build_report` computed: the statistics, tables by file name, figures by stem."""

    analysis: Analysis
    summary: dict
    tables: dict[str, pd.DataFrame]
    figures: dict[str, Figure]
    html: str


def build_report(web: GaitWeb, *, inputs: list[str] | None = None, rule: LabelRule = DEFAULT_RULE,
                 null: str = "uniform", chance: float | None = None, alternative: str = "two-sided") -> Report:
    """Compute every statistic, table and figure of a report (nothing is written)."""
    answers = web.answers()
    analysis = analyze(answers, rule=rule, null=null, chance=chance, alternative=alternative)
    summary = json_safe({"gaitweb_version": gaitweb_version(), "created": datetime.now(UTC).isoformat(),
                         "inputs": inputs or [], "n_edges": web.graph.number_of_edges(),
                         "n_labelled_pairs": len(web.labelled_pairs(rule)), **analysis.headline()})
    recognition = pd.DataFrame([r.headline() for r in analysis.recognition.values()])
    if not recognition.empty:
        recognition[["interval_low", "interval_high"]] = pd.DataFrame(recognition.pop("interval").tolist())
    per_reference = pd.concat([effect.per_reference.assign(question=q) for q, effect in analysis.reference.items()],
                              ignore_index=True) if analysis.reference else pd.DataFrame()
    tables = {
        "recognition.csv": recognition,
        "likert.csv": analysis.likert.reset_index(),
        "reference_effect.csv": pd.DataFrame([e.headline() for e in analysis.reference.values()]),
        "per_reference.csv": per_reference,
        "pairs_both_directions.csv": analysis.asymmetry.pairs,
        "ordinal_regression.csv": analysis.ordinal.coefficients.reset_index(),
        "answers.csv": answers,
        "gaitweb_edges.csv": web.edges_frame(),
    }
    figures = {"gaitweb": gaitweb_figure(web, rule), "likert": likert_figure(analysis.likert)}
    return Report(analysis, summary, tables, figures, _html(analysis, summary, tables, figures))


def write_report(report: Report, out_dir: str | os.PathLike) -> list[Path]:
    """Write a built report into ``out_dir`` (created if needed); returns the written paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".gaitweb-report-", dir=out_dir))
    try:
        for name, table in report.tables.items():
            table.to_csv(staging / name, index=False)
        for stem, figure in report.figures.items():
            save_figure(figure, staging / stem)
        (staging / "summary.json").write_text(json.dumps(report.summary, indent=2, allow_nan=False) + "\n",
                                              encoding="utf-8")
        (staging / "report.html").write_text(report.html, encoding="utf-8")
        written = []
        for path in sorted(staging.iterdir()):
            os.replace(path, out_dir / path.name)
            written.append(out_dir / path.name)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return written


# ---------------------------------------------------------------------- HTML
_STYLE = """
body { font-family: system-ui, sans-serif; max-width: 60rem; margin: 2rem auto; padding: 0 1rem; color: #222; }
h1 { font-size: 1.5rem; } h2 { font-size: 1.2rem; margin-top: 2rem; border-bottom: 1px solid #ddd; }
table { border-collapse: collapse; font-size: 0.85rem; margin: 0.5rem 0; }
th, td { padding: 0.2rem 0.6rem; border-bottom: 1px solid #eee; text-align: right; }
th { background: #f6f6f6; } figure { margin: 1rem 0; } img { max-width: 100%; }
.summary p { line-height: 1.5; } .note { color: #666; font-size: 0.85rem; }
"""


def _number(value: float | None, spec: str) -> str:
    return "–" if value is None else format(value, spec)


def _table_html(table: pd.DataFrame, max_rows: int = 60) -> str:
    if table.empty:
        return '<p class="note">(empty)</p>'
    shown = table.head(max_rows)
    more = f'<p class="note">{len(table) - max_rows} more rows in the CSV.</p>' if len(table) > max_rows else ""
    return shown.to_html(index=False, border=0, float_format=lambda x: f"{x:.4g}", na_rep="") + more


def _figure_html(figure: Figure, stem: str, caption: str) -> str:
    """The PNG embedded as a data URI (the report stays self-contained), the SVG linked beside it."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=110, bbox_inches="tight")
    data = base64.b64encode(buffer.getvalue()).decode("ascii")
    return (f'<figure><img alt="{html.escape(caption)}" src="data:image/png;base64,{data}">'
            f'<figcaption>{html.escape(caption)} (<a href="{stem}.svg">SVG</a>, '
            f'<a href="{stem}.png">PNG</a>)</figcaption></figure>')


def _html(analysis: Analysis, summary: dict, tables: dict[str, pd.DataFrame], figures: dict[str, Figure]) -> str:
    paragraphs = "".join(f"<p>{html.escape(line)}</p>" for line in plain_summary(analysis))
    rows = "".join(
        f"<tr><td>{q}</td><td style='text-align:left'>{html.escape(QUESTIONS[q])}</td><td>{h['n']}</td>"
        f"<td>{100 * h['accuracy']:.2f} %</td><td>{100 * h['interval'][0]:.2f}–{100 * h['interval'][1]:.2f} %</td>"
        f"<td>{_number(h['p_value'], '.3g')}</td><td>{100 * h['share_strongest']:.2f} %</td></tr>"
        for q, h in summary["questions"].items())
    head = ("<table><tr><th>question</th><th>text</th><th>n</th><th>recognized (recoded ≤ 3)</th>"
            "<th>95 % Wilson interval</th><th>p (exact binomial)</th><th>strongest (1)</th></tr>"
            f"{rows}</table>")
    first = next(iter(analysis.recognition.values()), None)
    null_note = (f'<p class="note">Null hypothesis: {html.escape(first.null_description)}; chance level '
                 f"{first.chance:.4f}; {first.alternative} test.</p>") if first else ""
    sections = [
        ("Summary", f'<div class="summary">{paragraphs}</div>'),
        ("Recognition of one's own gait", head + null_note),
        ("Answers per level (Figure 3)",
         _figure_html(figures["likert"], "likert", "Recoded answers per level and question")
         + _table_html(tables["likert.csv"])),
        ("The gait-web (Figure 2)",
         _figure_html(figures["gaitweb"], "gaitweb", "Vertices are gaits; arrows i → j are i's judgements of j: "
                      "green similar, red dissimilar, grey no label")),
        ("Does recognition depend on the reference gait?",
         _table_html(tables["reference_effect.csv"]) + _table_html(tables["per_reference.csv"])),
        ("Asymmetry: pairs judged in both directions",
         _table_html(pd.DataFrame([analysis.asymmetry.headline()]))
         + _table_html(analysis.asymmetry.asymmetric)),
        ("Ordinal regression of the recoded answers",
         f'<p class="note">{html.escape(analysis.ordinal.note or "")}</p>'
         + _table_html(tables["ordinal_regression.csv"])),
        ("Files", "<ul>" + "".join(f'<li><a href="{name}">{name}</a></li>'
                                   for name in ["summary.json", *tables]) + "</ul>"),
    ]
    body = "".join(f"<h2>{html.escape(title)}</h2>{content}" for title, content in sections)
    inputs = ", ".join(html.escape(str(i)) for i in summary["inputs"]) or "(in memory)"
    return (f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><title>gaitweb study report</title>"
            f"<style>{_STYLE}</style></head><body><h1>gaitweb study report</h1>"
            f"<p class='note'>Inputs: {inputs}. Created {summary['created']} by gaitweb "
            f"{summary['gaitweb_version']}.</p>{body}</body></html>\n")
