"""Quote the committed paper report (docs/paper/paper.md) in docs/benchmarks.md.

``python docs/quote_report.py`` replaces the section "### The report, quoted" of
docs/benchmarks.md (up to the next level-2 heading) with the report's body: its headings two
levels down, without its figures and without the per-cell tables of the readings (both stay in the
report itself). ``--check`` only says whether the quote is the report's (exit 1 if not), so a
commit that changes one without the other can be caught.

Why a script: the quote is 600 lines of tables that must say exactly what the report says; by
hand it drifts.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
HEADING = "### The report, quoted"
LEAD = ("From `docs/paper/paper.md` (its figures and the per-cell tables of the readings are in the "
        "report itself). ")


def quote(report: str) -> list[str]:
    """The report's body as the benchmarks page quotes it (lines, without newlines)."""
    lines = report.splitlines()
    start = next(i for i, s in enumerate(lines) if s.startswith("Made by "))
    out = [HEADING, "", LEAD + lines[start]]
    i = start + 1
    while i < len(lines):
        s = lines[i]
        if s.startswith("!["):  # a figure, a blank line and its caption: the report has them
            i += 4 if i + 2 < len(lines) and lines[i + 2].startswith("*") else 2
            continue
        if s.startswith("Every cell, ours"):  # a readings grid's per-cell table: in the report
            i += 2
            while i < len(lines) and lines[i].startswith("|"):
                i += 1
            i += 1
            continue
        out.append("##" + s if re.match(r"#{2,4} ", s) else s)
        i += 1
    while out and not out[-1]:
        out.pop()
    return out + ["", ""]


def splice(page: str, quoted: list[str]) -> str:
    """``page`` with its quoted section replaced by ``quoted``."""
    lines = page.splitlines()
    a = lines.index(HEADING)
    b = next(i for i in range(a + 1, len(lines)) if lines[i].startswith("## "))
    return "\n".join(lines[:a] + quoted + lines[b:]) + "\n"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="only check that the quote is the report's")
    args = ap.parse_args()
    page_path = DOCS / "benchmarks.md"
    page = page_path.read_text()
    new = splice(page, quote((DOCS / "paper" / "paper.md").read_text()))
    if args.check:
        same = new == page
        print("the quote is the report's" if same else "docs/benchmarks.md does not quote docs/paper/paper.md")
        return 0 if same else 1
    page_path.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
