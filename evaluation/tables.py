"""Markdown tables of a benchmark, laid out like the paper's Tables (means over the examples).

Semantic scores: the best of the 4 views per example (the paper's "best of 4"), then the mean
over examples; lengths relative to the base bounding-box diagonal. A metric that was not
computed shows ``n/c`` with the reason in a footnote, never a number.
"""

import math
from pathlib import Path

import pandas as pd

from evaluation.names import ABLATION, BASELINES, method_label
from meshon.io.atomic import write_text

BASELINE_COLUMNS = (*BASELINES, "ours")
ABLATION_COLUMNS = (*ABLATION, "ours")
# (column, row label, higher is better)
SEMANTIC_ROWS = (("clip_score", "CLIP (↑)", True), ("clip_iqa", "CLIP-IQA (↑)", True), ("vqa_score", "VQA (↑)", True))
PENETRATION_ROWS = (("intersecting_faces", "Intersecting faces (↓)", False),
                    ("max_penetration", "Max penetration (↓)", False))
TIGHTNESS_ROWS = (("region_gap_median", "Region gap median (↓)", False), ("region_gap_p90", "Region gap p90 (↓)", False),
                  ("region_within_1pct", "Region within 1% (↑)", True))
COST_ROWS = (("seconds", "Seconds (↓)", False),)
PER_EXAMPLE = ("example", "method", "status", "intersection_free", "intersecting_faces", "max_penetration",
               "region_gap_median", "region_gap_p90", "region_within_1pct", "clip_score", "clip_iqa", "vqa_score",
               "seconds", "cached", "note")


def _format(value: float) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "n/c"
    if float(value).is_integer() and abs(value) >= 1:
        return f"{value:.0f}"
    return f"{value:.4g}"


def markdown(header: list[str], rows: list[list[str]]) -> str:
    """A GitHub-flavoured Markdown table (first column left-aligned, the others centred)."""
    lines = ["| " + " | ".join(header) + " |", "|:--" + "|:-:" * (len(header) - 1) + "|"]
    return "\n".join(lines + ["| " + " | ".join(str(c) for c in row) + " |" for row in rows])


def _metric_table(table: pd.DataFrame, methods: tuple[str, ...], metrics: tuple) -> tuple[str, set[str]]:
    methods = tuple(m for m in methods if m in set(table["method"]))
    ok = table[table["status"] == "ok"]
    rows, notes, failures = [], set(), set()
    for column, title, higher in metrics:
        if column not in ok:
            continue
        means = {m: pd.to_numeric(ok.loc[ok["method"] == m, column], errors="coerce").mean() for m in methods}
        finite = {m: v for m, v in means.items() if not math.isnan(v)}
        best = (max if higher else min)(finite.values()) if finite else None
        cells = []
        for m in methods:
            text = _format(means[m])
            if text == "n/c" and (table.loc[table["method"] == m, "status"] != "ok").all():
                failures.update(table.loc[table["method"] == m, "status"])
                text = "failed²"
            elif text == "n/c":
                notes.update(_notes_for(table, m, column))
                text = "n/c¹"
            elif best is not None and len(finite) > 1 and means[m] == best:
                text = f"**{text}**"
            cells.append(text)
        rows.append([title, *cells])
    # the means of a method cover only its completed examples: say how many
    counts = [int((ok["method"] == m).sum()) for m in methods]
    rows.append(["Examples (n)", *counts])
    return markdown(["Metric", *(method_label(m) for m in methods)], rows), notes, failures


def _notes_for(table: pd.DataFrame, method: str, column: str) -> set[str]:
    notes = set()
    for text in table.loc[table["method"] == method, "semantic_notes"].fillna(""):
        notes.update(part.split(": ", 1)[1] for part in text.split("; ") if part.startswith(f"{column}: "))
    return notes or {"no value"}


def paper_tables(table: pd.DataFrame, cfg: dict) -> str:
    """The paper's Table 1 (alignment baselines, ablation) and Table 3 (penetration), plus per-example rows."""
    n = table["example"].nunique()
    ablation = {"leave_one_out": "each column is the full pipeline *without* that stage (Init: the file's "
                "orientation instead of the orientation search)", "cumulative": "each column is the pipeline "
                "stopped after that stage"}[cfg["ablation"]]
    parts, notes = [f"# Benchmark: {n} example(s), means over the examples each method completed (n)\n",
                    "Semantic scores: best of the views per example; lengths relative to the base bounding-box "
                    "diagonal; seconds: compute time of the stages that produce the result.\n"], set()
    failures: set[str] = set()
    sections = (
        ("## Alignment baselines", BASELINE_COLUMNS, SEMANTIC_ROWS + PENETRATION_ROWS + TIGHTNESS_ROWS + COST_ROWS, ""),
        ("## Ablation study", ABLATION_COLUMNS, SEMANTIC_ROWS + PENETRATION_ROWS + TIGHTNESS_ROWS + COST_ROWS,
         f"Ablation: {ablation}.\n"),
        ("## Penetration statistics", BASELINE_COLUMNS, PENETRATION_ROWS, ""),
    )
    for title, methods, metrics, note in sections:
        text, found, failed = _metric_table(table, methods, metrics)
        notes, failures = notes | found, failures | failed
        parts += [title + "\n", note, text + "\n"]
    if notes:
        parts.append("¹ not computed: " + "; ".join(sorted(n.removeprefix("not computed: ") for n in notes)) + "\n")
    if failures:
        parts.append("² every run of this method " + "; ".join(sorted(failures)) + "\n")
    columns = [c for c in PER_EXAMPLE if c in table]
    parts += ["## Per example\n", markdown(columns, [[_format(v) if isinstance(v, float) or v is None else v for v in row]
                                                     for row in table[columns].itertuples(index=False)]) + "\n"]
    return "\n".join(parts)


def write_tables(table: pd.DataFrame, path: Path, cfg: dict) -> str:
    text = paper_tables(table, cfg)
    write_text(path, text)
    return text
