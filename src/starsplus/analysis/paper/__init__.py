"""The paper report of ``starsplus experiment paper``: the paper's Manhattan tables, ours beside the
paper's, the readings of its text decided by them, and the status of every table and figure.

:func:`~starsplus.analysis.paper.report.write_paper_report` writes it (Markdown, HTML, JSON) from a
suite's finished cells; :mod:`~starsplus.analysis.paper.readings` is the distance from the paper's
values; ``items.toml`` lists the paper's tables and figures and the measured causes of the gaps.
"""
