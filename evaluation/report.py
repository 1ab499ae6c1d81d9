"""The benchmark's HTML report: summary tables, plots, and the renders of every result.

Self-contained folder: ``report.html`` with ``plots/*.png`` and ``renders/<example>/<method>_<view>.png``
beside it (copied from the evaluation artifacts), so the folder can be moved or published as is;
each exported result (``export``) links its ``examples/<example>/<method>/viewer.html``.
"""

import html
import shutil
from pathlib import Path

import pandas as pd

from evaluation.names import LABELS, SUMMARY, method_label
from evaluation.tables import paper_tables
from meshon.io.atomic import write_text

PLOTS = (("intersecting_faces", "intersecting faces"), ("max_penetration", "max penetration / base diagonal"),
         ("region_gap_median", "region gap median / base diagonal"), ("clip_score", "CLIP score (best view)"),
         ("clip_iqa", "CLIP-IQA (best view)"), ("vqa_score", "VQAScore (best view)"), ("seconds", "seconds"))


def _plot(table: pd.DataFrame, column: str, label: str, path: Path) -> bool:
    """Bar chart: mean over examples per method, one dot per example; False when nothing to plot."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    values = table.assign(v=pd.to_numeric(table[column], errors="coerce")).dropna(subset=["v"])
    if values.empty:
        return False
    methods = [m for m in LABELS if m in set(values["method"])]
    fig, ax = plt.subplots(figsize=(1.0 + 0.8 * len(methods), 3.0))
    means = [values.loc[values["method"] == m, "v"].mean() for m in methods]
    ax.bar(range(len(methods)), means, color="0.7")
    for i, m in enumerate(methods):
        ys = values.loc[values["method"] == m, "v"]
        ax.plot([i] * len(ys), ys, "k.", ms=4)
    ax.set_xticks(range(len(methods)), [method_label(m) for m in methods], rotation=30, ha="right")
    ax.set_ylabel(label)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return True


def _cell(value: object) -> str:
    if isinstance(value, float):
        return "n/c" if pd.isna(value) else f"{value:.4g}"
    return html.escape(str(value))


def write_report(table: pd.DataFrame, out: Path, cfg: dict) -> Path:
    """Write ``out/report.html`` (+ plots/, renders/)."""
    import markdown_it

    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>MeshOn benchmark</title><style>",
             "body{font-family:sans-serif;margin:2em}table{border-collapse:collapse;margin:1em 0}"
             "td,th{border:1px solid #ccc;padding:3px 8px;text-align:center}img{display:block}"
             ".renders td{vertical-align:top;font-size:small}</style></head><body>",
             markdown_it.MarkdownIt("commonmark", {"html": False}).enable("table").render(paper_tables(table, cfg))]
    parts.append("<h2>Plots</h2>")
    for column, label in PLOTS:
        if column in table and _plot(table, column, label, out / "plots" / f"{column}.png"):
            parts.append(f"<img src='plots/{column}.png' alt='{html.escape(label)}' style='display:inline'>")
    parts.append("<h2>Renders</h2>")
    for example, group in table.groupby("example", sort=False):
        parts.append(f"<h3>{html.escape(str(example))}</h3><table class='renders'>")
        for _, row in group.iterrows():
            images = [p for p in str(row.get("renders") or "").split(";") if p]
            cells = []
            for k, src in enumerate(images):
                dst = out / "renders" / str(example) / f"{row['method']}_{k}.png"
                dst.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(src, dst)
                cells.append(f"<td><img src='{dst.relative_to(out).as_posix()}' width='200'></td>")
            facts = "<br>".join(f"{k}: {_cell(row.get(k))}" for k in SUMMARY if k in row)
            viewer = out / "examples" / str(example) / str(row["method"]) / "viewer.html"  # methods in `export`
            if viewer.is_file():
                facts += f"<br><a href='{html.escape(viewer.relative_to(out).as_posix())}'>open the 3D viewer</a>"
            parts.append(f"<tr><th>{html.escape(method_label(row['method']))}<br><small>{html.escape(str(row['status']))}</small></th>"
                         f"{''.join(cells)}<td style='text-align:left'>{facts}</td></tr>")
        parts.append("</table>")
    parts.append("</body></html>")
    return write_text(out / "report.html", "\n".join(parts))
