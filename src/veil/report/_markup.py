"""HTML pieces of the report: escaping, number formatting, tables, figures, the page itself.

Plain strings; everything user-provided goes through :func:`escape`.
"""

from __future__ import annotations

import html
import platform
import time
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from .. import __version__

if TYPE_CHECKING:
    from ._context import ReportContext, SectionResult


def escape(text: Any) -> str:
    return html.escape(str(text), quote=True)


def format_value(value: Any, digits: int = 4) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        v = float(value)
        if not np.isfinite(v):
            return "—" if np.isnan(v) else ("∞" if v > 0 else "−∞")
        if v != 0 and (abs(v) >= 1e5 or abs(v) < 10 ** (-digits + 1)):
            return f"{v:.{digits - 1}e}"
        return f"{v:.{digits}g}"
    if value is None:
        return "—"
    return str(value)


def html_table(rows: Sequence[Mapping[str, Any]], caption: str = "",
               columns: Sequence[str] | None = None, cls: str = "") -> str:
    if not rows:
        return f'<p class="empty">{escape(caption)}: no rows</p>'
    cols = list(columns or rows[0].keys())
    head = "".join(f"<th>{escape(c)}</th>" for c in cols)

    def cell(v: Any) -> str:
        # text left-aligned, numbers right-aligned (tabular figures)
        num = isinstance(v, (int, float, np.number)) and not isinstance(v, bool)
        return f"<td>{escape(format_value(v))}</td>" if num or v is None else \
            f'<td class="t">{escape(format_value(v))}</td>'

    body = "\n".join("<tr>" + "".join(cell(r.get(c)) for c in cols) + "</tr>" for r in rows)
    cap = f"<caption>{escape(caption)}</caption>" if caption else ""
    klass = f' class="{escape(cls)}"' if cls else ""
    return (f'<div class="tablewrap"><table{klass}>{cap}<thead><tr>{head}</tr></thead>'
            f"<tbody>\n{body}\n</tbody></table></div>")


def figure_html(src: str, alt: str, caption: str = "", width: int | None = None) -> str:
    """A figure; ``caption`` is HTML (escape what comes from users before passing it)."""
    w = f' style="max-width:{width}px"' if width else ""
    cap = f"<figcaption>{caption}</figcaption>" if caption else ""
    return (f'<figure class="fig"{w}><img src="{escape(src)}" alt="{escape(alt)}" loading="eager">'
            f"{cap}</figure>")


def panel_html(src: str, alt: str, caption: str = "") -> str:
    """An image panel shown at a common width (small quick-mode images are enlarged)."""
    cap = f"<figcaption>{caption}</figcaption>" if caption else ""
    return (f'<figure class="panel"><img src="{escape(src)}" alt="{escape(alt)}" loading="eager">'
            f"{cap}</figure>")


def link_html(src: str, text: str) -> str:
    return f'<a href="{escape(src)}">{escape(text)}</a>'


def note_html(text: str, cls: str = "note") -> str:
    return f'<p class="{cls}">{text}</p>'


PAGE_CSS = """
body{font:15px/1.45 system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0;
color:#1d2125;background:#fafbfc}
header{background:#22313f;color:#fff;padding:18px 28px}
header h1{margin:0 0 4px;font-size:24px}header p{margin:0;opacity:.85}
nav{padding:10px 28px;background:#e8edf2;font-size:14px}
nav a{margin-right:14px;color:#22313f}
main{padding:8px 28px 40px;max-width:1400px}
section{background:#fff;border:1px solid #dde3e9;border-radius:6px;margin:18px 0;
padding:6px 18px 14px}
h2{font-size:19px;border-bottom:1px solid #e3e7eb;padding-bottom:4px}
h3{font-size:16px;margin:16px 0 6px}
.gallery{display:flex;flex-wrap:wrap;gap:10px;align-items:flex-start}
figure.fig{margin:6px 0;display:inline-block;vertical-align:top}
figure.fig img{max-width:100%;height:auto;border:1px solid #ccd3da;display:block}
figure.panel{margin:0;width:200px;display:inline-block;vertical-align:top}
figure.panel img{width:200px;height:auto;border:1px solid #ccd3da;display:block}
figure.panel figcaption{font-size:12px}
.grid{display:flex;flex-wrap:wrap;gap:8px;margin:6px 0 14px}
figcaption{font-size:13px;color:#4a545e;margin-top:3px;max-width:720px}
.tablewrap{overflow-x:auto;margin:8px 0}
table{border-collapse:collapse;font-size:13px;font-variant-numeric:tabular-nums}
caption{text-align:left;font-weight:600;padding:4px 0;color:#33404c}
th,td{border:1px solid #d5dbe1;padding:3px 8px;text-align:right}
th{background:#eef2f6}td:first-child,th:first-child,td.t{text-align:left}
tbody tr:nth-child(even){background:#f7f9fb}
.unavailable{background:#fff4e0;border-left:4px solid #e0a030;padding:8px 12px}
.failed{background:#fdecea;border-left:4px solid #d9534f;padding:8px 12px}
.note{color:#4a545e;font-size:13px}
.problems li{font-family:ui-monospace,monospace;font-size:13px}
pre{background:#f3f5f7;padding:10px;overflow-x:auto;font-size:12px}
footer{padding:10px 28px;color:#6a747e;font-size:12px}
"""


def page_html(ctx: ReportContext, sections: list[tuple[str, str, str, SectionResult]],
              failed: Sequence[tuple[str, str]], quick: bool) -> str:
    """The whole ``index.html``: header, highlights, input problems, sections, footer."""
    nav = "".join(f'<a href="#{key}">{escape(title)}</a>' for key, title, _, _ in sections)
    body = []
    hl = highlights(ctx.summary)
    if hl:
        items = "".join(f"<li>{x}</li>" for x in hl)
        body.append('<section id="highlights"><h2>Highlights of this run</h2>'
                    f"<ul>{items}</ul>" + note_html("Measured in this run, at the sizes stated "
                                                    "in each section.") + "</section>")
    if failed:
        items = "".join(f"<li>{escape(msg)}</li>" for _, msg in failed)
        block = (f"<p>{len(failed)} input(s) could not be used; the report covers the "
                 f"others.</p><ul class=\"problems\">{items}</ul>")
        body.append(f'<section id="problems"><h2>Problems with the inputs</h2>{block}'
                    "</section>")
    for key, title, content, res in sections:
        body.append(f'<section id="{escape(key)}"><h2>{escape(title)}</h2>\n{content}\n'
                    f'<p class="note">section time: {res.seconds:.2f} s</p></section>')
    mode = "quick mode (small sizes)" if quick else "full mode"
    stamp = time.strftime("%Y-%m-%d %H:%M:%S %Z")
    return f"""<!doctype html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>veil report</title>
<link rel="icon" href="data:,">
<style>{PAGE_CSS}</style>
</head>
<body>
<header><h1>veil report</h1>
<p>Vision through participating media — the thesis's figures and tables regenerated by
veil {escape(__version__)}; {escape(mode)}; {len(ctx.inputs)} image(s); {escape(stamp)}.</p>
</header>
<nav>{nav}<a href="report.json">report.json</a></nav>
<main>
{"".join(body)}
</main>
<footer>Static page: no script, no network; every figure and table has its data in
<code>assets/</code>. Python {escape(platform.python_version())} on {escape(platform.machine())}.
</footer>
</body>
</html>
"""


def highlights(summary: Mapping[str, Any]) -> list[str]:
    """One sentence per headline result that this run measured (HTML)."""
    out: list[str] = []
    fid = summary.get("apsf") or []
    cal = [r for r in fid if r.get("model") == "calibrated GGD" and "L1 vs oracle" in r]
    nn = [r for r in fid if r.get("model", "").startswith("Narasimhan") and "L1 vs oracle" in r]
    if cal and nn:
        out.append("APSF: against the photon Monte Carlo oracle the calibrated GGD is at "
                   f"L1 {min(r['L1 vs oracle'] for r in cal):.2f}–"
                   f"{max(r['L1 vs oracle'] for r in cal):.2f}, the Narasimhan–Nayar series "
                   f"at {min(r['L1 vs oracle'] for r in nn):.2f}–"
                   f"{max(r['L1 vs oracle'] for r in nn):.2f} (0 = identical shapes).")
    dec = summary.get("deconvolution") or []
    deg = [r for r in dec if r["result"] == "degraded"]
    wie = [r for r in dec if r["result"] == "Wiener"]
    if deg and wie:
        gain = np.mean([w["psnr_db"] - d["psnr_db"] for d, w in zip(deg, wie)])
        out.append(f"Deconvolution with the known APSF (Wiener) gains {gain:.1f} dB PSNR on "
                   "average over the weathered image.")
    med = summary.get("media_restoration") or []
    if med:
        def mean(label: str) -> float:
            v = [r["psnr_db"] for r in med if r["result"] == label]
            return float(np.mean(v)) if v else float("nan")
        parts = [f"{lab} {mean(lab):.1f} dB" for lab in
                 ("degraded", "veil, known medium + depth", "veil, blind",
                  "dark channel prior") if np.isfinite(mean(lab))]
        out.append("Media restoration, mean PSNR against the clear images: "
                   + ", ".join(parts) + ".")
    est = [r for r in summary.get("estimation") or [] if r.get("est method") == "fourier"]
    if est and all(f"est {k}" in est[0] for k in ("T1", "T2")):
        ok = [r for r in est if r.get("est determined", True)]
        errs = [abs(float(r[f"est {k}"]) / r[f"true {k}"] - 1.0) for r in ok
                for k in ("T1", "T2")
                if r[f"est {k}"] is not None and np.isfinite(float(r[f"est {k}"]))]
        text = f"Two-image estimation (Fourier), {len(est)} pair(s): "
        if errs:
            text += (f"optical thickness within {100 * max(errs):.0f} % of the truth where "
                     "the pair determines it")
        if len(ok) < len(est):
            text += ("; " if errs else "") + f"{len(est) - len(ok)} pair(s) flagged as not "
            text += "determined"
        out.append(text + ".")
    inv = (summary.get("invariance") or {}).get("mean_top1")
    if inv:
        best = sorted(inv.items(), key=lambda kv: -kv[1])[:3]
        out.append("Recognition through degradations: best mean top-1 retrieval "
                   + ", ".join(f"{escape(k)} {v:.2f}" for k, v in best)
                   + f" (of {len(inv)} families).")
    return out
