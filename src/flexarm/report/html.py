"""One-page HTML report: figures, the paper's claims beside ours, and the run records.

The page says what made it: the flexarm version, the date (UTC), the command (when
given) and links to its data files (the run records' JSON and the figures), all
relative to the page so that the folder can be moved as a whole.
"""

from __future__ import annotations

import datetime
import html
from pathlib import Path

from ..outputs import write_atomic
from .claims_table import verdict_text

__all__ = ["write_index"]

_CSS = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; color: #222; }
table { border-collapse: collapse; margin: 1em 0; font-size: 0.9em; }
th, td { border: 1px solid #bbb; padding: 4px 8px; text-align: left; vertical-align: top; }
th { background: #eee; }
td.ok { color: #176317; font-weight: bold; } td.bad { color: #a11; font-weight: bold; }
figure { margin: 1.5em 0; } figure img { max-width: 100%; border: 1px solid #ddd; }
figcaption { font-size: 0.9em; color: #444; }
"""

_RECORD_COLUMNS = (
    ("figure", "figure", None), ("arm", "arm", None), ("controller", "controller", None),
    ("payload_kg", "payload [g]", 1e3), ("payload_estimate_kg", "estimate [g]", 1e3),
    ("rms_tip_error_rad", "RMS tip error [mrad]", 1e3),
    ("max_tip_error_rad", "max tip error [mrad]", 1e3),
    ("final_tip_error_rad", "final tip error [mrad]", 1e3),
    ("max_current_A", "max current [A]", 1.0), ("stable", "stable", None),
)


_CLAIM_KEYS = ("section", "claim", "paper", "ours", "how", "tolerance", "departure")
_CLAIM_LABELS = ("section", "claim", "paper", "flexarm", "verdict", "how we measure", "tolerance",
                 "depends on")


def _cell(value, scale) -> str:
    if value is None:
        return "—"
    if scale is not None and isinstance(value, (int, float)) and not isinstance(value, bool):
        return f"{value * scale:.4g}"
    return html.escape(str(value))


def _provenance(command: str | None, data_files: list[tuple[str, str]],
                figures: list[tuple[str, str]], date: datetime.datetime | None) -> str:
    from ..version import __version__

    when = (date or datetime.datetime.now(datetime.timezone.utc)).strftime("%Y-%m-%d %H:%M UTC")
    made = f"Made by flexarm {html.escape(__version__)} on {html.escape(when)}"
    if command:
        made += f" with <code>{html.escape(command)}</code>"
    links = [f"<a href='{html.escape(name)}'>{html.escape(name)}</a> ({html.escape(what)})"
             for name, what in data_files]
    links += [f"<a href='{html.escape(name)}'>{html.escape(name)}</a>" for name, _ in figures]
    data = f"<p>Data files: {', '.join(links)}.</p>" if links else ""
    return f"<p class='provenance'>{made}.</p>{data}"


def write_index(path: Path, *, title: str, figures: list[tuple[str, str]], claims: list[dict],
                records: list[dict], notes: list[str] = (), command: str | None = None,
                data_files: list[tuple[str, str]] = (),
                date: datetime.datetime | None = None) -> Path:
    """Write ``index.html`` (through a temporary file, with a new file's permissions).

    Parameters
    ----------
    figures
        ``(file name, caption)``, relative to the page; shown and linked.
    claims
        ``Claim.as_dict()`` of :mod:`flexarm.experiments.claims`, in table order.
    data_files
        ``(file name, description)`` of other files the page goes with (e.g.
        ``("summary.json", "run records")``), linked.
    command
        The command line that made the page, shown with the flexarm version and
        ``date`` (default: now, UTC).
    """
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>",
             f"<style>{_CSS}</style></head><body><h1>{html.escape(title)}</h1>",
             _provenance(command, list(data_files), figures, date)]
    for note in notes:
        parts.append(f"<p>{html.escape(note)}</p>")
    parts.append("<h2>The paper's claims beside ours</h2><p>Each row is a row of "
                 "<code>flexarm/experiments/claims.toml</code>; <em>ours</em> rows are our departures, "
                 "judged on the paper's criterion.</p><table><tr>"
                 + "".join(f"<th>{label}</th>" for label in _CLAIM_LABELS) + "</tr>")
    for claim in claims:
        ok = claim["holds"]
        cells = "".join(f"<td>{html.escape(str(claim[key] or '—'))}</td>" for key in _CLAIM_KEYS[:4])
        cells += f"<td class='{'ok' if ok else 'bad'}'>{html.escape(verdict_text(claim).strip('*'))}</td>"
        cells += "".join(f"<td>{html.escape(str(claim[key] or '—'))}</td>" for key in _CLAIM_KEYS[4:])
        parts.append(f"<tr>{cells}</tr>")
    parts.append("</table><h2>Figures</h2>")
    for name, caption in figures:
        parts.append(f"<figure><img src='{html.escape(name)}' alt='{html.escape(caption)}'>"
                     f"<figcaption>{html.escape(caption)}</figcaption></figure>")
    parts.append("<h2>Run records</h2><table><tr>"
                 + "".join(f"<th>{html.escape(label)}</th>" for _, label, _ in _RECORD_COLUMNS) + "</tr>")
    for record in records:
        parts.append("<tr>" + "".join(f"<td>{_cell(record.get(key), scale)}</td>"
                                      for key, _, scale in _RECORD_COLUMNS) + "</tr>")
    parts.append("</table><p>Metric windows: RMS and max error over the whole run, final error at "
                 "the last sample, stability judged on the last 0.3 s (settled within 2 % of the "
                 "move, or its peak error over the last 0.15 s at most 0.8 times that over the 0.15 s "
                 "before and within 10 % of the move over the whole 0.3 s).</p></body></html>")
    path = Path(path)
    write_atomic(path, "\n".join(parts))
    return path
