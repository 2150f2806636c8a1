"""One self-contained HTML page: the runs' metadata, what is missing, the fits, the
figures (embedded as base64 PNG), the points and the units. No external resource, so the
file can be mailed or opened offline."""

from __future__ import annotations

import base64
import html
import math
from collections.abc import Mapping, Sequence
from dataclasses import fields
from datetime import UTC, datetime
from pathlib import Path

from rig import __version__
from rig.report import columns
from rig.report.runs import Campaign
from rig.report.tables import FitRow, Point, mm_s, unit_rows

CSS = """
body{font-family:system-ui,sans-serif;margin:1.5em auto;max-width:1300px;color:#222}
h1{font-size:1.5em} h2{font-size:1.2em;border-bottom:1px solid #ccc;margin-top:1.6em}
table{border-collapse:collapse;font-size:12px;margin:.5em 0}
td,th{border:1px solid #ccc;padding:2px 6px;text-align:left;vertical-align:top}
th{background:#f0f0f0} tr.gap td{background:#fff2f0} .num{text-align:right}
img{max-width:100%;border:1px solid #ddd;margin:.5em 0} .warn{color:#a40}
dl{font-size:13px;margin:.3em 0} dt{font-weight:600;margin-top:.3em} dd{margin-left:1.5em}
pre{background:#f7f7f7;padding:.5em;font-size:11px;overflow:auto;max-height:30em}
details{margin:.5em 0}
"""


def _e(v: object) -> str:
    return html.escape(str(v))


def _cell(v: object) -> str:
    if isinstance(v, float):
        return "<td class=num></td>" if math.isnan(v) else f"<td class=num>{v:.5g}</td>"
    if isinstance(v, bool):
        return f"<td>{'yes' if v else 'NO'}</td>"
    if isinstance(v, int):
        return f"<td class=num>{v}</td>"
    return f"<td>{_e(v)}</td>"


def _table(header: Sequence[str], rows: Sequence[Sequence[object]],
           row_class: Sequence[str] | None = None) -> str:
    head = "".join(f"<th>{_e(h)}</th>" for h in header)
    body = []
    for i, r in enumerate(rows):
        cls = f' class="{row_class[i]}"' if row_class and row_class[i] else ""
        body.append(f"<tr{cls}>" + "".join(_cell(v) for v in r) + "</tr>")
    return f"<table><tr>{head}</tr>{''.join(body)}</table>"


def _img(path: Path, alt: str) -> str:
    data = base64.b64encode(path.read_bytes()).decode("ascii")
    return f'<img alt="{_e(alt)}" src="data:image/png;base64,{data}">'


def render(campaign: Campaign, pts: Sequence[Point], fits: Sequence[FitRow],
           figures: Mapping[str, Path]) -> str:
    """The page's HTML text."""
    now = datetime.now(UTC).strftime("%Y-%m-%d %H:%M UTC")
    titles = ", ".join(sorted({r.title for r in campaign.runs}))
    parts = [f"<!doctype html><html><head><meta charset=utf-8><title>sonorig report: "
             f"{_e(titles)}</title><style>{CSS}</style></head><body>",
             f"<h1>sonorig report: {_e(titles)}</h1>",
             f"<p>{len(campaign.runs)} run file(s), {len(campaign.pulls)} pulls analysed, "
             f"{len(campaign.gaps)} gap(s). Made {now} by sonorig {_e(__version__)} "
             f"(<code>rig report</code>).</p>"]
    parts.append("<h2>Runs</h2>")
    meta = [("file", "path"), ("run id", "run_id"), ("protocol", "title"),
            ("protocol file", "protocol_file"), ("protocol sha256", "protocol_sha256"),
            ("status", "status"), ("reason", "reason"), ("start", "start_time"),
            ("end", "end_time"), ("units planned", "n_planned"), ("units done", "n_done"),
            ("order / seed", None), ("rig config", "rig_config_file"),
            ("simulated", None), ("software", "software_version"), ("host", "host")]
    rows = []
    for label, attr in meta:
        vals: list[object] = []
        for r in campaign.runs:
            if label == "order / seed":
                vals.append(f"{r.order} / {r.seed}")
            elif label == "simulated":
                vals.append(f"yes, seed {r.sim_seed}, config {r.sim_config or 'built-in'}"
                            if r.sim else "no")
            else:
                vals.append(getattr(r, attr or ""))
        rows.append([label, *vals])
    parts.append(_table(["", *[r.run_id for r in campaign.runs]], rows))
    unfinished = [r for r in campaign.runs if r.status != "done"]
    for r in unfinished:
        parts.append(f"<p class=warn>Run {_e(r.run_id)} is <b>{_e(r.status)}</b> "
                     f"({_e(r.reason)}): what it holds is reported, the rest is listed as "
                     "gaps.</p>")
    parts.append("<h2>Gaps: planned units with no usable pull</h2>")
    if campaign.gaps:
        parts.append(_table(["run", "unit", "label", "what"],
                            [[g.run_id, g.unit_id, g.label, g.what] for g in campaign.gaps],
                            ["gap"] * len(campaign.gaps)))
    else:
        parts.append("<p>None: every planned unit finished and gave a pull or its "
                     "preparation.</p>")
    bad = [r for r in campaign.pulls if r.note]
    if bad:
        parts.append(f"<p class=warn>{len(bad)} pull(s) with a remark: "
                     + "; ".join(f"{_e(r.unit_id)}: {_e(r.note)}" for r in bad[:20])
                     + ("; ..." if len(bad) > 20 else "") + ". A pull that is not steady is "
                     "left out of its point's mean when the point has a steady pull.</p>")
    unsteady = [p for p in pts if not p.steady]
    if unsteady:
        parts.append(f"<p class=warn>{len(unsteady)} point(s) not steady, drawn hollow and "
                     "grey and left out of every fit (rows <i>left out: not steady</i> in "
                     "the fits): " + "; ".join(
                         f"{_e(p.series)} {_e(p.vibration)} V = {mm_s(p.velocity_m_s)} mm/s"
                         for p in unsteady[:20]) + ("; ..." if len(unsteady) > 20 else "")
                     + "</p>")
    if campaign.notes:
        parts.append("<h2>Assumptions</h2><ul>" + "".join(f"<li>{_e(n)}</li>"
                                                        for n in campaign.notes) + "</ul>")
    parts.append("<h2>Fits</h2>")
    parts.append(fits_table(fits) if fits else "<p>No fit: too few points.</p>")
    parts.append("<h2>Figures</h2>")
    captions = {
        "figure3": "Figure 3: wire mu_eff against V; error bars: rms over repeats; dashed: "
                   "the fitted mu = V / V*; hollow grey points: not steady, left out of "
                   "the fits.",
        "figure5": "Figure 5: beads. F_b = F(wire + bead) - F(wire alone) at the same V and "
                   "vibration.",
        "figure2": "Figure 2: accelerometer rms against the drive frequency.",
        "compaction": "Compaction: lid height (and packing fraction) during preparation.",
        "pulls": "Example pulls: the raw (or decimated) force, the steady window the "
                 "analysis chose (green; hatched grey where the pull reached no steady "
                 "state), and its mean.",
    }
    for name, path in figures.items():
        parts.append(f"<figure>{_img(path, name)}<figcaption>{_e(captions.get(name, name))}"
                     "</figcaption></figure>")
    if not figures:
        parts.append("<p>No figure: no data yet.</p>")
    parts.append("<h2>Points (mean over repeats)</h2>")
    pnames = [f.name for f in fields(Point) if f.name != "units"]
    parts.append(_table(*columns.table(pnames, [[getattr(p, n) for n in pnames]
                                                for p in pts])))
    parts.append("<h2>Units</h2><details><summary>one row per unit "
                 f"({len(campaign.pulls)} pulls, {len(campaign.gaps)} gaps)</summary>")
    header, urows = columns.table(*unit_rows(campaign))
    parts.append(_table(header, urows, ["gap" if str(r[header.index("note")]).startswith(
        "GAP") else "" for r in urows]))
    parts.append("</details>")
    for r in campaign.runs:
        ev = [e for e in r.events if e[0] not in ("unit_start", "unit_done")]
        parts.append(f"<details><summary>{_e(r.run_id)}: protocol text and {len(ev)} "
                     f"events</summary><pre>{_e(r.protocol_text)}</pre>")
        if ev:
            parts.append(_table(["kind", "message", "t (s)", "unit"], [list(e) for e in ev]))
        parts.append("</details>")
    parts.append("</body></html>")
    return "\n".join(parts)


def fits_table(fits: Sequence[FitRow]) -> str:
    """The fits as fits.csv has them, but each quantity's definition (long, the same on
    every row of it) said once under the table instead of in a column of every row."""
    fnames = [f.name for f in fields(FitRow) if f.name != "definition"]
    table = _table(*columns.fit_table(fnames, [[getattr(f, n) for n in fnames]
                                               for f in fits]))
    said = dict.fromkeys((f.parameter, f.definition) for f in fits if f.definition)
    if not said:
        return table
    return (table + "<details open><summary>What each quantity is (the definition "
            "column of fits.csv)</summary><dl>"
            + "".join(f"<dt>{_e(par)}</dt><dd>{_e(text)}</dd>" for par, text in said)
            + "</dl></details>")


def write_page(path: Path, campaign: Campaign, pts: Sequence[Point], fits: Sequence[FitRow],
               figures: Mapping[str, Path]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render(campaign, pts, fits, figures), encoding="utf-8")
    return path
