"""Regenerate the screenshots (docs/running.md) of ``starsplus report``, ``compare`` and ``animate``.

Usage (two run directories of the real Manhattan Sunday, RP and RPMP)::

    starsplus run manhattan_sunday --out runs/rp
    starsplus run manhattan_sunday --set constraints.max_walk_m=400 --out runs/rpmp
    python docs/make_screenshots.py runs/rp runs/rpmp

Writes ``docs/img/report.png``, ``compare.png`` and ``animate.png`` with headless Chromium
(:mod:`starsplus.analysis.report.browser`), offline.
"""

from __future__ import annotations

import sys
from pathlib import Path

from starsplus.analysis.report import browser
from starsplus.analysis.report.animate import parse_clock, write_animation
from starsplus.analysis.report.html import write_comparison, write_report
from starsplus.rundir.read import RunDir

IMG = Path(__file__).parent / "img"


def main(rp: Path, rpmp: Path) -> None:
    work = IMG / "_pages"
    report = write_report(rpmp, work / "report.html")
    errs = browser.screenshot(report, IMG / "report.png", width=1260, height=1500, offline=True)
    compare = write_comparison([rp, rpmp], work / "compare.html", ["RP", "RPMP 400 m"])
    errs += browser.screenshot(compare, IMG / "compare.png", width=1260, height=1000, offline=True)
    start = parse_clock("18:00", RunDir(rpmp).run.get("start_datetime"))
    anim = write_animation(rpmp, work / "animation.html", start_s=start, duration_s=1200)
    errs += browser.screenshot(anim, IMG / "animate.png", width=1280, height=800, offline=True,
                               wait_js="document.body.dataset.ready === '1'",
                               actions=["window.starsplusAnim.seek(600)", lambda page: page.wait_for_timeout(300)])
    if errs:
        raise SystemExit(f"page errors: {errs}")
    print(f"screenshots in {IMG}")


if __name__ == "__main__":
    main(Path(sys.argv[1]), Path(sys.argv[2]))
