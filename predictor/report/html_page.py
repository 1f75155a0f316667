"""A self-contained HTML page: inline style, images by relative path, nothing fetched.

The metric tables come as the markdown of :mod:`predictor.metrics.report` (headings, pipe
tables and plain lines, nothing else); :func:`markdown_to_html` turns exactly that subset
into HTML, every text escaped.
"""

from __future__ import annotations

import html
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

_STYLE = """
body { font-family: sans-serif; margin: 2em; max-width: 1400px; color: #222; }
h1 { font-size: 1.4em; } h2 { font-size: 1.15em; margin-top: 1.6em; } h3 { font-size: 1em; }
table { border-collapse: collapse; margin: 0.6em 0 1.2em; font-size: 0.85em; }
th, td { border: 1px solid #bbb; padding: 0.2em 0.6em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
th { background: #eee; }
figure { margin: 0.8em 0 1.6em; } figcaption { font-size: 0.85em; color: #555; }
img { max-width: 100%; border: 1px solid #ddd; }
pre { background: #f6f6f6; padding: 0.8em; overflow-x: auto; font-size: 0.8em; }
"""


@dataclass(frozen=True, kw_only=True)
class PageImage:
    """An image beside the page: its file name (relative to the page) and its caption."""

    file: str
    caption: str


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _is_separator(line: str) -> bool:
    return all(set(c) <= set("-: ") and c for c in _cells(line))


def markdown_to_html(text: str) -> str:
    """HTML of markdown made of ``#`` headings, pipe tables (a header line, a ``|---|``
    line, rows) and paragraphs; every text is escaped."""
    out: list[str] = []
    lines = text.splitlines()
    i = 0
    while i < len(lines):
        line = lines[i].strip()
        if not line:
            i += 1
            continue
        if line.startswith("#"):
            level = min(len(line) - len(line.lstrip("#")) + 1, 6)
            out.append(f"<h{level}>{html.escape(line.lstrip('#').strip())}</h{level}>")
            i += 1
            continue
        if line.startswith("|") and i + 1 < len(lines) and _is_separator(lines[i + 1]):
            header = "".join(f"<th>{html.escape(c)}</th>" for c in _cells(line))
            rows = []
            i += 2
            while i < len(lines) and lines[i].strip().startswith("|"):
                cells = "".join(f"<td>{html.escape(c)}</td>" for c in _cells(lines[i]))
                rows.append(f"<tr>{cells}</tr>")
                i += 1
            out.append(
                f"<table><thead><tr>{header}</tr></thead><tbody>{''.join(rows)}</tbody></table>"
            )
            continue
        out.append(f"<p>{html.escape(line)}</p>")
        i += 1
    return "\n".join(out)


def page_html(
    *,
    title: str,
    images: Sequence[PageImage],
    tables_markdown: str,
    configs: Mapping[str, Any],
    notes: Sequence[str] = (),
) -> str:
    """The whole page: title, notes, images with captions, the metric tables, the configs."""
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        f"<title>{html.escape(title)}</title>",
        f"<style>{_STYLE}</style>",
        "</head>",
        "<body>",
        f"<h1>{html.escape(title)}</h1>",
    ]
    parts += [f"<p>{html.escape(n)}</p>" for n in notes]
    parts.append("<h2>Plots</h2>")
    for image in images:
        src = html.escape(image.file, quote=True)
        caption = html.escape(image.caption)
        parts.append(
            f'<figure><img src="{src}" alt="{caption}"><figcaption>{caption}</figcaption></figure>'
        )
    parts += ["<h2>Metrics</h2>", markdown_to_html(tables_markdown), "<h2>Configuration</h2>"]
    for name, config in configs.items():
        text = json.dumps(config, indent=2, sort_keys=True, default=str)
        parts.append(
            f"<details open><summary>{html.escape(name)}</summary><pre>{html.escape(text)}</pre></details>"
        )
    parts += ["</body>", "</html>", ""]
    return "\n".join(parts)
