"""Figures of a study: the gait-web (paper, Figure 2) and the Likert bar chart (paper, Figure 3).

Matplotlib's object API (``Figure``, no pyplot) renders without a display and without global state;
every figure is written as PNG and SVG next to each other.
"""

from __future__ import annotations

from pathlib import Path

import networkx as nx
import numpy as np
import pandas as pd
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import FancyArrowPatch

from .gaitweb import GaitWeb
from .recode import DISSIMILAR, SIMILAR, LabelRule

LABEL_COLOURS = {SIMILAR: "#2e9e44", DISSIMILAR: "#d62728", None: "#a0a0a0"}
GENDER_COLOURS = {"female": "#f4c2d7", "male": "#b7d3f2"}
QUESTION_COLOURS = {"Q1": "#7f7f7f", "Q2": "#1f77b4"}
FORMATS = ("png", "svg")
DEFAULT_RULE = LabelRule()
MAX_ARROWS = 400
MAX_NODE_LABELS = 120


def save_figure(figure: Figure, stem: str | Path) -> list[Path]:
    """Write ``stem.png`` and ``stem.svg``; returns the paths."""
    stem = Path(stem)
    paths = [stem.with_name(f"{stem.name}.{fmt}") for fmt in FORMATS]
    for path in paths:
        figure.savefig(path, dpi=150, bbox_inches="tight")
    return paths


def gaitweb_figure(web: GaitWeb, rule: LabelRule = DEFAULT_RULE, title: str | None = None) -> Figure:
    """Vertices on a circle, one arrow per judgement i → j: green similar, red dissimilar, grey unlabelled.

    Parallel edges (the same pair in several studies) and the two directions of a pair bend apart. Above
    `MAX_ARROWS` judgements the edges become one collection of straight lines (arrow patches cost about
    10 ms each to render) and above `MAX_NODE_LABELS` gaits the vertices lose their names; the title says so.
    """
    graph = web.graph
    nodes = sorted(graph.nodes, key=lambda n: (str(graph.nodes[n].get("gender", "")), str(n)))
    size = max(6.0, min(14.0, 0.3 * len(nodes)))
    figure = Figure(figsize=(size, size))
    ax = figure.add_subplot()
    ax.set_aspect("equal")
    ax.axis("off")
    if not nodes:
        ax.set_title("empty gait-web")
        return figure
    positions = nx.circular_layout(nodes)
    attribute = rule.question.lower()
    edges = [(source, target, rule.label(data[attribute]) if attribute in data else None)
             for source, target, data in graph.edges(data=True)]
    notes = []
    if len(edges) <= MAX_ARROWS:
        seen: dict[tuple[str, str], int] = {}
        for source, target, label in edges:
            parallel = seen.get((source, target), 0)
            seen[(source, target)] = parallel + 1
            ax.add_patch(FancyArrowPatch(positions[source], positions[target], arrowstyle="-|>", mutation_scale=10,
                                         connectionstyle=f"arc3,rad={0.08 + 0.06 * parallel}",
                                         color=LABEL_COLOURS[label], lw=1.0, alpha=0.85, shrinkA=9, shrinkB=9,
                                         zorder=1))
    else:
        segments = np.array([(positions[source], positions[target]) for source, target, _ in edges])
        colours = [LABEL_COLOURS[label] for *_, label in edges]
        ax.add_collection(LineCollection(segments, colors=colours, linewidths=0.4, alpha=0.5, zorder=1))
        notes.append(f"lines without arrowheads above {MAX_ARROWS} judgements")
    xy = np.array([positions[n] for n in nodes])
    colours = [GENDER_COLOURS.get(str(graph.nodes[n].get("gender")), "#e0e0e0") for n in nodes]
    named = len(nodes) <= MAX_NODE_LABELS
    ax.scatter(xy[:, 0], xy[:, 1], s=260 if named else max(4.0, 20000 / len(nodes)), c=colours,
               edgecolors="#333333", linewidths=0.8 if named else 0.0, zorder=2)
    if named:
        font = 7 if len(nodes) > 30 else 8
        for name, (x, y) in zip(nodes, xy, strict=True):
            ax.annotate(str(name), (x, y), ha="center", va="center", fontsize=font, zorder=3)
    else:
        notes.append(f"names omitted above {MAX_NODE_LABELS} gaits")
    ax.set_xlim(-1.15, 1.15)
    ax.set_ylim(-1.15, 1.15)
    handles = [Line2D([], [], color=LABEL_COLOURS[SIMILAR], label="similar"),
               Line2D([], [], color=LABEL_COLOURS[DISSIMILAR], label="dissimilar"),
               Line2D([], [], color=LABEL_COLOURS[None], label="no label")]
    handles += [Line2D([], [], marker="o", ls="", markerfacecolor=c, markeredgecolor="#333333", label=g)
                for g, c in GENDER_COLOURS.items()]
    ax.legend(handles=handles, loc="lower right", fontsize=8, frameon=False)
    heading = (f"Gait-web: {graph.number_of_nodes()} gaits, {graph.number_of_edges()} judgements "
               f"(labels from {rule.question})")
    ax.set_title(title or heading + (f"\n({'; '.join(notes)})" if notes else ""), fontsize=10)
    return figure


def likert_figure(likert: pd.DataFrame) -> Figure:
    """Grouped bars of answer counts per recoded level, one colour per question (`stats.likert_table`)."""
    figure = Figure(figsize=(8, 4))
    ax = figure.add_subplot()
    questions = [q for q in QUESTION_COLOURS if f"{q}_count" in likert]
    width = 0.8 / max(len(questions), 1)
    levels = likert.index.to_numpy()
    for offset, question in enumerate(questions):
        x = levels + (offset - (len(questions) - 1) / 2) * width
        ax.bar(x, likert[f"{question}_count"], width=width, color=QUESTION_COLOURS[question], label=question)
    ticks = [f"{level}\n{meaning.replace(' ', chr(10), 1)}" for level, meaning in zip(levels, likert["meaning"],
                                                                                    strict=True)]
    ax.set_xticks(levels, ticks, fontsize=7)
    ax.set_xlabel("recoded answer")
    ax.set_ylabel("answers")
    ax.legend(frameon=False)
    ax.set_title("Answers per level (1 = own gait much better, 7 = reference much better)", fontsize=10)
    ax.spines[["top", "right"]].set_visible(False)
    return figure


def draw_gaitweb(web: GaitWeb, stem: str | Path, rule: LabelRule = DEFAULT_RULE) -> list[Path]:
    """Draw the gait-web to ``stem.png`` and ``stem.svg``."""
    return save_figure(gaitweb_figure(web, rule), stem)


def draw_likert(likert: pd.DataFrame, stem: str | Path) -> list[Path]:
    """Draw the Likert bar chart to ``stem.png`` and ``stem.svg``."""
    return save_figure(likert_figure(likert), stem)
