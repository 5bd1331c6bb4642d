"""The configuration reference, generated from the pydantic schema of :mod:`starsplus.config`.

:func:`reference_markdown` walks :class:`~starsplus.config.ScenarioConfig` and every section model
it reaches (a field whose type is a pydantic model, also as ``X | None`` or ``list[X]``), and
writes one Markdown table per section: the dotted key, its type (the choices of a ``Literal``, the
bounds of ``gt`` / ``ge`` / ``lt`` / ``le``), its default and the field's ``description``; the
first paragraph of the section model's docstring introduces the table. Nothing is written by hand,
so the reference cannot drift from the schema; ``docs/configuration.md`` is its output::

    python -m starsplus.analysis.configdoc > docs/configuration.md

(``tests/test_configdoc.py`` fails when the committed file differs.)
"""

from __future__ import annotations

import re
import sys
import types
import typing
from dataclasses import dataclass
from typing import Any, Literal

from pydantic import BaseModel
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined

from starsplus.config import ScenarioConfig

__all__ = ["Row", "Section", "main", "missing_descriptions", "reference_markdown", "sections"]

#: Default texts that are words, not values (values are TOML: a text default is always quoted).
_WORDS = ("required", "unset", "its defaults")

#: The command that regenerates ``docs/configuration.md`` (named in its header and in the test's message).
REGENERATE = "python -m starsplus.analysis.configdoc > docs/configuration.md"

_HEADER = f"""\
# Configuration reference

<!-- Generated from the pydantic schema (src/starsplus/config.py) by src/starsplus/analysis/configdoc.py:
     do not edit by hand; regenerate with `{REGENERATE}`. -->

A scenario is a TOML file (the built-in ones are in `src/starsplus/scenarios/`); `starsplus run
--set section.key=value` and the Python API's `overrides={{"section.key": value}}` change one key.
Unknown keys are errors, and every error names the file and the dotted key. Times are in seconds,
distances in metres, unless a key says otherwise.

This page is generated from the schema itself (`src/starsplus/config.py`), so it says what the
code accepts: regenerate it with `{REGENERATE}`
(`tests/test_configdoc.py` fails when it is out of date). In the tables, *required* means the
key must be given, *optional* that it may hold no value (*unset*: what leaving out a key whose
default is unset gives, or `None` from Python), and a bound such as `> 0` is checked when the
file is read. Some rules across keys (e.g. `constraints.compute_delay_s` below
`constraints.max_wait_s`) are checked too and are not listed here.

Longer notes on many keys (the paper's terms, its own words where it has them, and our readings
where it is silent) are in [configuration-notes.md](configuration-notes.md); the file layouts that
`network.format` and `demand.format` name are in [input-formats.md](input-formats.md).
"""


@dataclass(frozen=True)
class Row:
    """One key of a section: what a table row of the reference shows.

    Attributes
    ----------
    key : str
        The dotted key, e.g. ``network.speed_mph`` (``fleet.shifts.vehicles`` for a key of each
        ``[[fleet.shifts]]`` entry).
    type : str
        The type as shown, e.g. ``float`` or ``"speed" | "network"`` (a ``Literal``'s choices).
    qualifiers : tuple of str
        ``optional`` when the key may be unset (None), and the bounds, e.g. ``> 0``, ``<= 64``.
    default : str
        The default as TOML would write it, or ``required``, ``unset``, ``its defaults`` (a section).
    description : str
        The field's ``description`` (empty when the schema has none).
    section : str or None
        For a field that is itself a section, that section's key (``demand.compose``), else None.
    """

    key: str
    type: str
    qualifiers: tuple[str, ...]
    default: str
    description: str
    section: str | None = None


@dataclass(frozen=True)
class Section:
    """One section (a pydantic model) of the scenario: its key, heading, introduction and rows.

    Attributes
    ----------
    key : str
        The dotted key of the section (``""`` for the top level).
    heading : str
        ``[network]``, ``[demand.compose]``, ``[[fleet.shifts]]`` or ``Top level``.
    intro : str
        The first paragraph of the model's docstring, in Markdown.
    rows : tuple of Row
        Its keys, in the schema's order.
    depth : int
        0 for the top level and its sections, 1 for a section inside one, and so on.
    """

    key: str
    heading: str
    intro: str
    rows: tuple[Row, ...]
    depth: int


# ----------------------------------------------------------------------------------- the schema walk


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    """The pydantic models an annotation names (``X``, ``X | None``, ``list[X]``, ...)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    out: list[type[BaseModel]] = []
    for arg in typing.get_args(annotation):
        out.extend(m for m in _models_in(arg) if m not in out)
    return out


def _is_list(annotation: Any) -> bool:
    """Whether the annotation (its ``None`` alternative aside) is a list or tuple."""
    args = [a for a in _alternatives(annotation) if a is not type(None)]
    return len(args) == 1 and typing.get_origin(args[0]) in (list, tuple)


def _alternatives(annotation: Any) -> tuple[Any, ...]:
    """The members of a union (``X | Y`` or ``Union[X, Y]``), else the annotation alone."""
    if typing.get_origin(annotation) in (typing.Union, types.UnionType):
        return typing.get_args(annotation)
    return (annotation,)


def _type_name(annotation: Any) -> str:
    """One alternative of a type, as the reference shows it (TOML's words: array, table)."""
    origin = typing.get_origin(annotation)
    if origin is Literal:
        return " | ".join(f'"{v}"' if isinstance(v, str) else _toml(v) for v in typing.get_args(annotation))
    if origin in (list, tuple, set, frozenset):
        items = [a for a in typing.get_args(annotation) if a is not Ellipsis]
        item = _type_name(items[0]) if items else "values"
        return "array of tables" if item == "table" else f"array of {item}"
    if origin is dict:
        args = typing.get_args(annotation)
        return f"table of {_type_name(args[1])}" if len(args) == 2 else "table"
    if origin in (typing.Union, types.UnionType):
        return " | ".join(_type_name(a) for a in typing.get_args(annotation))
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return "table"
    if annotation is Any:
        return "any"
    return getattr(annotation, "__name__", str(annotation))


def _bounds(info: FieldInfo) -> list[str]:
    """The field's numeric and length constraints, e.g. ``["> 0", "<= 64"]``."""
    out = []
    for m in info.metadata:
        for attr, sign in (("gt", ">"), ("ge", ">="), ("lt", "<"), ("le", "<="), ("multiple_of", "multiple of"),
                           ("min_length", "length >="), ("max_length", "length <=")):
            value = getattr(m, attr, None)
            if value is not None and not callable(value):
                out.append(f"{sign} {_toml(value)}")
    return out


def _type_text(info: FieldInfo) -> tuple[str, tuple[str, ...]]:
    """The type (its alternatives but None) and its qualifiers: ``optional`` when None is allowed, the bounds."""
    alts = _alternatives(info.annotation)
    shown = " | ".join(_type_name(a) for a in alts if a is not type(None))
    return shown, tuple((["optional"] if type(None) in alts else []) + _bounds(info))


def _toml(value: Any) -> str:
    """A default value as TOML writes it (``true``, ``"text"``, ``17.5``, ``[]``, ``{ a = 1 }``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        text = repr(value)
        return text.removesuffix(".0")
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_toml(v) for v in value) + "]"
    if isinstance(value, dict):
        if not value:
            return "{}"
        keys = (k if re.fullmatch(r"[A-Za-z0-9_-]+", str(k)) else _toml(str(k)) for k in value)
        return "{ " + ", ".join(f"{k} = {_toml(v)}" for k, v in zip(keys, value.values())) + " }"
    return str(value)


def _default_text(info: FieldInfo) -> str:
    """The default column: ``required``, ``unset`` (None), ``its defaults`` (a section) or the value as TOML."""
    if info.default_factory is not None:
        value = info.default_factory()  # type: ignore[call-arg]  # no validated-data factories here
    elif info.default is PydanticUndefined:
        return "required"
    else:
        value = info.default
    if value is None:
        return "unset"
    return "its defaults" if isinstance(value, BaseModel) else _toml(value)


def _markdown(text: str) -> str:
    """A docstring's reST markup (````x````, ``:mod:`x```) as Markdown, on one line."""
    text = re.sub(r":[a-z]+:`~?([^`]+)`", r"`\1`", text)
    text = text.replace("``", "`")
    return " ".join(text.split())


def _intro(model: type[BaseModel]) -> str:
    """The first paragraph of the model's docstring, in Markdown, less a leading ``[section]:`` (the heading)."""
    doc = (model.__doc__ or "").strip()
    text = _markdown(re.split(r"\n\s*\n", doc, maxsplit=1)[0]) if doc else ""
    text = re.sub(r"^`\[\[?[\w.]+\]\]?`:\s*", "", text)
    return text[:1].upper() + text[1:]


def _heading(key: str, info: FieldInfo | None) -> str:
    """A section's heading: ``[key]``, ``[[key]]`` for an array of tables, ``Top level`` for the root."""
    if not key:
        return "Top level"
    return f"[[{key}]]" if info is not None and _is_list(info.annotation) else f"[{key}]"


def sections(model: type[BaseModel] = ScenarioConfig) -> list[Section]:
    """Every section of the schema, depth first in the schema's order (a section before its own).

    Parameters
    ----------
    model : pydantic model class
        The root (default: :class:`~starsplus.config.ScenarioConfig`, the whole TOML file).

    Returns
    -------
    list of Section
        The root first (key ``""``), then each field whose type is a pydantic model, recursively.
    """
    out: list[Section] = []

    def walk(m: type[BaseModel], prefix: str, info: FieldInfo | None, depth: int) -> None:
        rows: list[Row] = []
        nested: list[tuple[type[BaseModel], str, FieldInfo]] = []
        for name, field in m.model_fields.items():
            key = f"{prefix}{field.alias or name}"
            subs = _models_in(field.annotation)
            sub_key = key if subs else None
            shown, qualifiers = _type_text(field)
            rows.append(Row(key, shown, qualifiers, _default_text(field), _markdown(field.description or ""), sub_key))
            nested.extend((sub, key, field) for sub in subs)
        here = prefix.rstrip(".")
        out.append(Section(here, _heading(here, info), _intro(m), tuple(rows), depth))
        for sub, key, field in nested:
            walk(sub, f"{key}.", field, depth + (1 if prefix else 0))

    walk(model, "", None, 0)
    return out


def missing_descriptions(model: type[BaseModel] = ScenarioConfig) -> list[str]:
    """Dotted keys whose field has no ``description`` (sections aside: their docstring describes them)."""
    return [r.key for s in sections(model) for r in s.rows if not r.description and r.section is None]


# ------------------------------------------------------------------------------------------ Markdown


def _cell(text: str) -> str:
    """Text safe inside a Markdown table cell: one line, pipes escaped, and outside code spans
    ``*`` escaped (``c1*delta + c2*t_hold`` is no emphasis) and ``<`` before a letter (``<dir>`` no tag)."""
    pieces = re.split(r"(`[^`]*`)", " ".join(text.split()))
    for i in range(0, len(pieces), 2):  # the even pieces are outside code spans
        pieces[i] = re.sub(r"<(?=[A-Za-z/!?])", "&lt;", pieces[i].replace("*", "\\*"))
    return "".join(pieces).replace("|", "\\|")


def _code(text: str) -> str:
    """``text`` as inline code (empty text stays empty)."""
    return f"`{text}`" if text else ""


def _table(section: Section, headings: dict[str, str]) -> list[str]:
    """The Markdown table of one section; ``headings`` maps a section's key to its heading."""
    lines = ["| key | type | default | description |", "|---|---|---|---|"]
    for r in section.rows:
        desc = r.description
        if r.section is not None:
            see = f"see `{headings.get(r.section, r.section)}`"
            desc = f"{desc}; {see}" if desc else see
        default = r.default if r.default in _WORDS else _code(r.default)
        kind = ", ".join([_code(r.type), *r.qualifiers])
        lines.append(f"| {_code(r.key)} | {_cell(kind)} | {_cell(default)} | {_cell(desc)} |")
    return lines


def reference_markdown() -> str:
    """The configuration reference: a header, then one Markdown table per section of the schema.

    Returns
    -------
    str
        What ``docs/configuration.md`` holds (ends with a newline); the same for the same schema.
    """
    parts = [_HEADER]
    every = sections()
    headings = {s.key: s.heading for s in every}
    for s in every:
        level = "#" * (2 + s.depth)
        block = [f"{level} {_code(s.heading) if s.key else s.heading}", ""]
        if s.intro:
            block += [s.intro, ""]
        block += _table(s, headings)
        parts.append("\n".join(block) + "\n")
    return "\n".join(parts)


def main() -> None:
    """Print the reference (UTF-8) on standard output: ``python -m starsplus.analysis.configdoc``."""
    sys.stdout.buffer.write(reference_markdown().encode("utf-8"))
    sys.stdout.flush()


if __name__ == "__main__":
    main()
