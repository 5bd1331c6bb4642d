"""A report as a list of blocks (headings, paragraphs, tables, lists, figures), written as Markdown
and as one self-contained HTML page from the same blocks."""

from __future__ import annotations

import base64
import html
import re
from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class Block:
    """One piece of a report: ``kind`` is ``h`` (``level``, ``text``), ``p`` (``text``), ``table``
    (``head``, ``rows``), ``list`` (``items``) or ``img`` (``path`` of a PNG, ``text`` its caption).
    Text may hold Markdown's ``**bold**`` and ``` `code` ```, rendered in both outputs."""

    kind: str
    text: str = ""
    level: int = 2
    head: list[str] = field(default_factory=list)
    rows: list[list[str]] = field(default_factory=list)
    items: list[str] = field(default_factory=list)
    path: Path | None = None


def h(text: str, level: int = 2) -> Block:
    """A heading of ``level`` (1 the title)."""
    return Block("h", text, level=level)


def p(text: str) -> Block:
    """A paragraph."""
    return Block("p", text)


def table(head: list[str], rows: list[list[str]]) -> Block:
    """A table: its header and rows of cells (text)."""
    return Block("table", head=head, rows=rows)


def bullets(items: list[str]) -> Block:
    """A bulleted list."""
    return Block("list", items=items)


def img(path: Path, caption: str) -> Block:
    """A figure: a PNG file and its caption."""
    return Block("img", caption, path=path)


def _cell(text: str) -> str:
    return str(text).replace("|", "/").replace("\n", " ")


def markdown(blocks: list[Block], base: Path) -> str:
    """The blocks as Markdown; figures are linked relative to ``base`` (the report's folder)."""
    out: list[str] = []
    for b in blocks:
        if b.kind == "h":
            out += ["#" * b.level + " " + b.text, ""]
        elif b.kind == "p":
            out += [b.text, ""]
        elif b.kind == "table":
            out.append("| " + " | ".join(_cell(c) for c in b.head) + " |")
            out.append("|" + "---|" * len(b.head))
            out += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in b.rows]
            out.append("")
        elif b.kind == "list":
            out += [f"- {item}" for item in b.items] + [""]
        elif b.kind == "img" and b.path is not None:
            out += [f"![{b.text}]({b.path.relative_to(base).as_posix()})", "", f"*{b.text}*", ""]
    return "\n".join(out).rstrip() + "\n"


_BOLD = re.compile(r"\*\*(.+?)\*\*")
_CODE = re.compile(r"`([^`]+)`")


def _inline(text: str) -> str:
    return _CODE.sub(r"<code>\1</code>", _BOLD.sub(r"<b>\1</b>", html.escape(str(text), quote=False)))


def page(title: str, blocks: list[Block], css: str) -> str:
    """The blocks as one HTML page, the figures embedded (``data:`` URIs): it can be opened offline."""
    body: list[str] = []
    for b in blocks:
        if b.kind == "h":
            body.append(f"<h{b.level}>{_inline(b.text)}</h{b.level}>")
        elif b.kind == "p":
            body.append(f"<p>{_inline(b.text)}</p>")
        elif b.kind == "table":
            head = "".join(f"<th>{_inline(c)}</th>" for c in b.head)
            rows = "".join("<tr>" + "".join(f"<td>{_inline(c)}</td>" for c in row) + "</tr>" for row in b.rows)
            body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>")
        elif b.kind == "list":
            body.append("<ul>" + "".join(f"<li>{_inline(i)}</li>" for i in b.items) + "</ul>")
        elif b.kind == "img" and b.path is not None:
            data = base64.b64encode(b.path.read_bytes()).decode()
            body.append(f'<figure><img alt="{html.escape(b.text)}" src="data:image/png;base64,{data}">'
                        f"<figcaption>{_inline(b.text)}</figcaption></figure>")
    return (f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}</title>"
            f"<style>{css}</style></head><body>{''.join(body)}</body></html>\n")
