"""A self-contained HTML page: styles and images inline, nothing fetched from anywhere.

Every string that comes from input (file names, trial names, error sentences) passes
through `text`, which escapes it for HTML text and attribute values alike.
"""

from __future__ import annotations

import base64
import html
import math
import shlex
from dataclasses import dataclass, field

__all__ = ["Provenance", "number_cell", "page", "png_img", "provenance_section", "text"]

CSS = """
body { font-family: system-ui, sans-serif; margin: 1.5em auto; max-width: 70em;
       padding: 0 1em; color: #222; line-height: 1.4; }
h1 { font-size: 1.5em; margin-bottom: 0.2em; }
h2 { font-size: 1.15em; margin-top: 1.6em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: 0.5em 0; }
th, td { padding: 0.2em 0.6em; border-bottom: 1px solid #e4e4e4; text-align: left;
         vertical-align: top; }
th { background: #f3f3f3; }
td.num { text-align: right; font-variant-numeric: tabular-nums; }
tr.failed td { background: #fde8e8; }
td.warn { color: #a33; font-weight: bold; }
td.error { font-size: 0.85em; max-width: 32em; }
table.sortable th { cursor: pointer; user-select: none; }
table.sortable th[data-order="asc"]::after { content: " \\25B2"; }
table.sortable th[data-order="desc"]::after { content: " \\25BC"; }
figure { margin: 1em 0; }
figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption, p.note { color: #555; font-size: 0.9em; }
pre { background: #f6f6f6; padding: 0.6em; overflow-x: auto; white-space: pre-wrap; }
"""


@dataclass(frozen=True)
class Provenance:
    """What made a report: the command, the software, and the trial when there is one.

    Attributes:
        command: the command line as it was run (argv).
        versions: package name -> version (None where not installed), ``python`` too.
        commit: exosim's git commit, or None outside a git checkout.
        trial_path: the trial file analysed (None for a batch).
        trial_sha256: the trial file's SHA-256, where it was computed anyway (a batch).
    """

    command: tuple[str, ...]
    versions: dict[str, str | None] = field(default_factory=dict)
    commit: str | None = None
    trial_path: str | None = None
    trial_sha256: str | None = None


def text(value: object) -> str:
    """`value` as HTML-escaped text (quotes too, so it is safe in attribute values)."""
    return html.escape(str(value), quote=True)


def page(title: str, body: str, *, script: str = "") -> str:
    """A whole HTML document: `title` (escaped here), `body` (HTML), an inline `script`."""
    script_tag = f"<script>{script}</script>\n" if script else ""
    return (
        '<!DOCTYPE html>\n<html lang="en">\n<head>\n<meta charset="utf-8">\n'
        '<meta name="viewport" content="width=device-width, initial-scale=1">\n'
        f"<title>{text(title)}</title>\n<style>{CSS}</style>\n</head>\n<body>\n"
        f"{body}\n{script_tag}</body>\n</html>\n"
    )


def png_img(png: bytes, alt: str) -> str:
    """An ``<img>`` holding the PNG as a base64 data URI."""
    data = base64.b64encode(png).decode("ascii")
    return f'<img alt="{text(alt)}" src="data:image/png;base64,{data}">'


def number_cell(value: float | int | None, fmt: str) -> str:
    """A right-aligned cell showing `value` in `fmt` (``.1f``), its exact value in
    ``data-value`` (Python's round-trip text) for sorting; "—" and no value when it is
    missing or NaN."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return '<td class="num" data-value="">—</td>'
    return f'<td class="num" data-value="{value!r}">{value:{fmt}}</td>'


def provenance_section(provenance: Provenance) -> str:
    """The "How it was made" section: trial file, command line, exosim's commit, versions."""
    rows = []
    if provenance.trial_path is not None:
        rows.append(("trial file", provenance.trial_path))
    if provenance.trial_sha256 is not None:
        rows.append(("trial SHA-256", provenance.trial_sha256))
    rows.append(("exosim commit", provenance.commit or "unknown (not run from a git checkout)"))
    rows += [(name, version or "not installed") for name, version in provenance.versions.items()]
    table = "".join(f"<tr><th>{text(k)}</th><td>{text(v)}</td></tr>" for k, v in rows)
    return (
        "<h2>How it was made</h2>\n"
        f"<pre>{text(shlex.join(provenance.command))}</pre>\n"
        f'<table id="provenance">{table}</table>'
    )
