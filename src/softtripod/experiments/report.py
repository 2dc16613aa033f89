"""The reproduction report as a list of blocks, rendered to Markdown and to a standalone HTML page.

Blocks are plain tuples so that the content is written once: ``("h", level, text)``,
``("p", text)``, ``("table", header, rows)``, ``("img", path, caption)``, ``("code", text)``.
Values in tables are formatted by :func:`fmt` (None -> a dash).
"""

from __future__ import annotations

import html
import math
from pathlib import Path

from .._io import atomic_write
from ..errors import ParameterError

__all__ = ["fmt", "metrics_table", "render_markdown", "render_html", "write_report"]


def fmt(value, digits: int = 3) -> str:
    """A table cell: None or NaN -> "-", floats with ``digits`` significant digits, others as str.

    Parameters
    ----------
    value : object
        The value.
    digits : int
        Significant digits for floats.
    """
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        if not math.isfinite(value):
            return "-"
        return f"{value:.{digits}g}"
    return str(value)


def metrics_table(metrics: dict, metric_names, experiments=None, controllers=None) -> tuple[list, list]:
    """(header, rows) of a table with one row per (experiment, controller) run and one column per metric.

    Parameters
    ----------
    metrics : dict
        ``metrics[experiment][controller][metric]``.
    metric_names : sequence of str
        Columns, in order.
    experiments, controllers : sequence of str, optional
        Restrict and order the rows (default: the mapping's order).
    """
    header = ["experiment", "controller", *metric_names]
    rows = []
    for exp in experiments or list(metrics):
        runs = metrics.get(exp, {})
        for ctrl in controllers or list(runs):
            if ctrl in runs:
                rows.append([exp, ctrl, *(fmt(runs[ctrl].get(m)) for m in metric_names)])
    return header, rows


def render_markdown(blocks, base: Path | None = None) -> str:
    """Markdown text of ``blocks``; image paths are written relative to ``base`` when given.

    Parameters
    ----------
    blocks : sequence of tuple
        The report's blocks (see the module docstring).
    base : Path, optional
        Directory the report is written in.
    """
    out = []
    for block in blocks:
        kind = block[0]
        if kind == "h":
            out.append("#" * block[1] + " " + block[2])
        elif kind == "p":
            out.append(block[1])
        elif kind == "code":
            out.append("```\n" + block[1].rstrip("\n") + "\n```")
        elif kind == "table":
            header, rows = block[1], block[2]
            lines = ["| " + " | ".join(map(str, header)) + " |", "|" + "---|" * len(header)]
            lines += ["| " + " | ".join(map(str, row)) + " |" for row in rows]
            out.append("\n".join(lines))
        elif kind == "img":
            out.append(f"![{block[2]}]({_relative(Path(block[1]), base)})\n\n*{block[2]}*")
        else:
            raise ParameterError("The 'blocks' parameter of render_markdown has an unknown block "
                                 f"kind {kind!r}")
    return "\n\n".join(out) + "\n"


def _is_under(path: Path, base: Path) -> bool:
    try:
        Path(path).resolve().relative_to(Path(base).resolve())
        return True
    except ValueError:
        return False


def _relative(path: Path, base: Path | None) -> str:
    if base is not None and _is_under(path, base):
        return Path(path).resolve().relative_to(Path(base).resolve()).as_posix()
    return Path(path).as_posix()


def render_html(blocks, title: str, base: Path | None = None) -> str:
    """A standalone HTML page of ``blocks`` (images referenced relative to ``base``).

    Parameters
    ----------
    blocks : sequence of tuple
        The report's blocks.
    title : str
        The page title.
    base : Path, optional
        Directory the page is written in.
    """
    esc = html.escape
    body = []
    for block in blocks:
        kind = block[0]
        if kind == "h":
            body.append(f"<h{block[1]}>{esc(block[2])}</h{block[1]}>")
        elif kind == "p":
            body.append(f"<p>{esc(block[1])}</p>")
        elif kind == "code":
            body.append(f"<pre>{esc(block[1])}</pre>")
        elif kind == "table":
            head = "".join(f"<th>{esc(str(h))}</th>" for h in block[1])
            rows = "".join("<tr>" + "".join(f"<td>{esc(str(c))}</td>" for c in row) + "</tr>"
                           for row in block[2])
            body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>")
        elif kind == "img":
            src = esc(_relative(Path(block[1]), base))
            body.append(f'<figure><img src="{src}" alt="{esc(block[2])}">'
                        f"<figcaption>{esc(block[2])}</figcaption></figure>")
        else:
            raise ParameterError("The 'blocks' parameter of render_html has an unknown block kind "
                                 f"{kind!r}")
    style = ("body{font-family:sans-serif;max-width:72em;margin:2em auto;padding:0 1em}"
             "table{border-collapse:collapse;font-size:0.85em}td,th{border:1px solid #bbb;padding:2px 6px;"
             "text-align:right}th{background:#eee}img{max-width:100%}pre{background:#f5f5f5;padding:0.5em}")
    return (f"<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>{esc(title)}</title>"
            f"<style>{style}</style></head><body>\n" + "\n".join(body) + "\n</body></html>\n")


def write_report(blocks, out_dir, title: str) -> tuple[Path, Path]:
    """Write ``report.md`` and ``report.html`` in ``out_dir``; returns both paths.

    Parameters
    ----------
    blocks : sequence of tuple
        The report's blocks.
    out_dir : str or Path
        Destination directory (must exist).
    title : str
        The HTML page title.
    """
    out_dir = Path(out_dir)
    md = out_dir / "report.md"
    page = out_dir / "report.html"
    for path, text in ((md, render_markdown(blocks, out_dir)), (page, render_html(blocks, title, out_dir))):
        with atomic_write(path) as fh:
            fh.write(text)
    return md, page
