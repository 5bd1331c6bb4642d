"""The documentation stays true: the configuration reference is the schema's, examples load, links resolve.

``docs/configuration.md`` is generated from the pydantic schema by :mod:`starsplus.analysis.configdoc`; the
committed file must be what the generator writes today, and every key of every section must be in
it. The example files of ``docs/input-formats.md`` load as written, and its TOML snippets are valid
scenario sections. Every relative link of ``README.md`` and ``docs/*.md`` (images included; ``docs/paper`` and the
generated ``docs/api`` aside) must point to a file that exists, and a ``#fragment`` to a heading of
that file.
"""

from __future__ import annotations

import re
import subprocess
import sys
import typing
from pathlib import Path
from typing import Literal

import numpy as np
import pytest
from pydantic import BaseModel, Field

from starsplus import api
from starsplus.config import ScenarioConfig, parse_config
from starsplus.analysis.configdoc import (
    REGENERATE,
    missing_descriptions,
    reference_markdown,
    sections,
)

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = ROOT / "docs" / "configuration.md"
FORMATS = ROOT / "docs" / "input-formats.md"

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib


# ------------------------------------------------------------------------------------ the reference


def test_committed_reference_is_current():
    committed = REFERENCE.read_text(encoding="utf-8") if REFERENCE.is_file() else ""
    assert committed == reference_markdown(), (
        f"docs/configuration.md is not what the schema gives (src/starsplus/config.py changed?); regenerate it "
        f"from the repository root with `{REGENERATE}`")


def test_module_prints_the_reference():
    r = subprocess.run([sys.executable, "-m", "starsplus.analysis.configdoc"], capture_output=True, cwd=ROOT, timeout=120,
                       check=False)
    assert r.returncode == 0, r.stderr.decode()
    assert r.stdout.decode("utf-8") == reference_markdown()


def _keys(model: type[BaseModel], prefix: str = "") -> list[str]:
    """Every dotted key of the schema, walked independently of the generator."""
    out = []
    for name, field in model.model_fields.items():
        key = prefix + (field.alias or name)
        out.append(key)
        todo = [field.annotation]
        while todo:
            t = todo.pop()
            if isinstance(t, type) and issubclass(t, BaseModel):
                out.extend(_keys(t, key + "."))
            else:
                todo.extend(typing.get_args(t))
    return out


def test_every_key_of_every_section_appears():
    text = reference_markdown()
    keys = _keys(ScenarioConfig)
    assert {"network.speed_mph", "demand.compose.counts", "fleet.shifts.end_s", "ilp.cost", "output.dir"} <= set(keys)
    missing = [k for k in keys if f"| `{k}` |" not in text]
    assert not missing, f"keys of the schema missing from the reference: {missing}"
    for heading in ("## Top level", "## `[network]`", "### `[demand.compose]`", "### `[[fleet.shifts]]`",
                    "## `[ilp]`", "## `[output]`"):
        assert f"\n{heading}\n" in text, heading


def _row(key: str) -> list[str]:
    line = next(ln for ln in reference_markdown().splitlines() if ln.startswith(f"| `{key}` |"))
    return [c.strip() for c in re.split(r"(?<!\\)\|", line)[1:-1]]


def test_rows_show_choices_bounds_defaults_and_descriptions():
    assert _row("network.day")[1:3] == ['`"week" \\| "sat" \\| "sun"`', '`"sun"`']
    assert _row("network.speed_mph")[1:3] == ["`float`, > 0", "`17.5`"]
    assert _row("constraints.max_wait_s")[3] == ScenarioConfig.model_fields["constraints"].annotation.model_fields[
        "max_wait_s"].description
    assert _row("network.hour")[1] == "`int`, >= 0, <= 23"
    assert _row("network.max_memory_gb")[1:3] == ["`float`, optional, > 0", "unset"]
    assert _row("network")[2] == "required" and _row("fleet")[2] == "its defaults"
    assert _row("demand.compose.records")[2] == "required"
    assert _row("demand.compose.counts")[2].startswith("`{ Manhattan = 246029,")
    assert _row("dispatch.pruning")[2] == "`true`"
    assert _row("fleet.shifts")[1:3] == ["`array of tables`", "`[]`"]
    assert "c1\\*delta" in _row("dispatch.batch_cost")[3]  # no emphasis
    assert "&lt;dir>" in _row("output.checkpoint_s")[3]  # no HTML tag


def test_sections_follow_any_nested_model():
    """Sections come from the types, not a list: ``X | None``, ``list[X]`` and nesting are found."""

    class Inner(BaseModel):
        """``[root.mid.inner]``: the innermost table.

        A second paragraph, not shown."""

        a: int = Field(1, gt=0, description="an *int*")

    class Item(BaseModel):
        """One item."""

        b: Literal["x", "y"] = "x"

    class Mid(BaseModel):
        inner: Inner = Field(default_factory=Inner)
        items: list[Item] = Field(default_factory=list)

    class Root(BaseModel):
        """The root."""

        mid: Mid | None = None
        name: str = "n"

    got = sections(Root)
    assert [(s.key, s.heading, s.depth) for s in got] == [
        ("", "Top level", 0), ("mid", "[mid]", 0), ("mid.inner", "[mid.inner]", 1), ("mid.items", "[[mid.items]]", 1)]
    assert got[2].intro == "The innermost table."
    assert [(r.key, r.type, r.qualifiers, r.default) for r in got[2].rows] == [("mid.inner.a", "int", ("> 0",), "1")]
    assert got[0].rows[0].section == "mid" and got[0].rows[0].qualifiers == ("optional",)
    assert got[3].rows[0].type == '"x" | "y"'
    assert missing_descriptions(Root) == ["name", "mid.items.b"]


def test_every_key_has_a_description():
    missing = missing_descriptions()
    assert not missing, f"keys without a description in src/starsplus/config.py: {missing}"


# ---------------------------------------------------------------------------- input-format examples


def _examples() -> dict[str, str]:
    """The example files of docs/input-formats.md: ``<!-- example: NAME -->`` then a fenced block."""
    text = FORMATS.read_text(encoding="utf-8")
    return {m.group(1): m.group(2)
            for m in re.finditer(r"<!-- example: (\S+) -->\n```[a-z]*\n(.*?)^```", text, re.DOTALL | re.MULTILINE)}


@pytest.fixture(scope="module")
def examples(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("input-formats")
    for name, content in _examples().items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text(content, encoding="utf-8")
    return folder


TINY_IDS = [101, 102, 103, 104]
NETWORKS = {"graphml": ({"path": "tiny.graphml"}, TINY_IDS), "wallar": ({"path": "wallar", "format": "wallar"}, TINY_IDS),
            "dimacs": ({"path": "tiny-d.gr"}, [1, 2, 3, 4]), "csv": ({"path": "tiny"}, TINY_IDS),
            "fleetpy": ({"path": "networks/herald"}, [0, 1, 2, 3])}  # its stop-only node 4 left out


def test_every_layout_has_its_examples():
    assert set(_examples()) == {"tiny.graphml", "wallar/points.csv", "wallar/edges.csv", "wallar/sun.csv", "tiny-d.gr",
                                "tiny-d.co", "tiny/nodes.csv", "tiny/edges.csv", "trips_tlc.csv", "2013-09-01_trips.csv",
                                "trip_nodes.csv", "requests.csv", "networks/herald/base/nodes.csv",
                                "networks/herald/base/edges.csv", "networks/herald/base/crs.info", "trips_herald.csv",
                                "trips_green.csv"}


@pytest.mark.parametrize("layout", NETWORKS)
def test_network_examples_load(examples: Path, layout: str):
    section, ids = NETWORKS[layout]
    scenario = api.Scenario.from_dict({"network": section, "demand": {"format": "synthetic"}}, base=examples)
    net = api.load_network(scenario)
    assert sorted(np.asarray(net.node_ids).tolist()) == ids
    assert net.n_edges == 5


DEMANDS = {
    "tlc": ({"path": "trips_tlc.csv", "format": "tlc", "passengers": "file"}, 2, [1, 2]),
    "nodes": ({"path": "2013-09-01_trips.csv", "format": "nodes", "nodes": "trip_nodes.csv", "time_unit": "min",
               "time_jitter_s": 60}, 3, [1, 1, 1]),
    "table": ({"path": "requests.csv", "format": "table", "passengers": "file"}, 3, [1, 2, 1]),
    "tlc, own column names": ({"path": "trips_green.csv", "format": "tlc", "passengers": "file", "columns": {
        "pickup_datetime": "ptime", "dropoff_datetime": "dtime", "passenger_count": "npass", "pickup_lon": "olng",
        "pickup_lat": "olat", "dropoff_lon": "dlng", "dropoff_lat": "dlat"}}, 3, [1, 3, 1]),
}


@pytest.mark.parametrize("layout", DEMANDS)
def test_demand_examples_load(examples: Path, layout: str):
    section, kept, passengers = DEMANDS[layout]
    scenario = api.Scenario.from_dict({"network": {"path": "tiny"}, "demand": section}, base=examples)
    _, req = api.load_demand(scenario)
    assert len(req) == kept and sorted(req.passengers.tolist()) == sorted(passengers)
    if layout == "tlc":  # the third row has a zero coordinate
        assert req.cleaning["zero_coordinates"] == 1


@pytest.mark.parametrize(("stop_only", "n_nodes", "n_edges"), [("drop", 4, 5), ("route", 5, 7)])
def test_fleetpy_example_loads(examples: Path, stop_only: str, n_nodes: int, n_edges: int):
    """The FleetPy example: UTM coordinates by its crs.info, the stop-only node kept out of routing by
    default, the request there placed on the nearest routable node."""
    scenario = api.Scenario.from_dict({"network": {"path": "networks/herald", "stop_only": stop_only},
                                       "demand": {"path": "trips_herald.csv", "format": "fleetpy",
                                                  "passengers": "file"}}, base=examples)
    net, req = api.load_demand(scenario)
    assert (net.n_nodes, net.n_edges) == (n_nodes, n_edges)
    assert np.allclose(net.lat[:4], [40.7484, 40.7490, 40.7479, 40.7473], atol=1e-5)
    assert np.allclose(net.lon[:4], [-73.9857, -73.9843, -73.9835, -73.9849], atol=1e-5)
    assert len(req) == 3 and sorted(req.passengers.tolist()) == [1, 1, 2]
    row = int(np.flatnonzero(req.request_id == 1)[0])
    start = int(np.asarray(net.node_ids)[req.origin[row]])
    assert (start, round(float(req.origin_snap_m[row]))) == ((1, 56) if stop_only == "drop" else (4, 0))


def test_toml_snippets_are_valid_sections():
    text = FORMATS.read_text(encoding="utf-8")
    snippets = re.findall(r"^```toml\n(.*?)^```", text, re.DOTALL | re.MULTILINE)
    assert len(snippets) >= 10
    for snippet in snippets:
        data = tomllib.loads(snippet)
        data.setdefault("network", {"format": "synthetic"})
        data.setdefault("demand", {"format": "synthetic"})
        parse_config(data, "docs/input-formats.md")


# ------------------------------------------------------------------------------------------- links

_LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")


def _pages() -> list[Path]:
    return [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]


def _unfenced(text: str) -> str:
    """Markdown without its fenced code blocks."""
    return re.sub(r"^(```|~~~).*?^\1[^\n]*$", "", text, flags=re.MULTILINE | re.DOTALL)


def _prose(text: str) -> str:
    """Markdown without fenced code blocks and inline code (links there are not links)."""
    return re.sub(r"`+[^`\n]*`+", "", _unfenced(text))


def _anchors(path: Path) -> set[str]:
    """GitHub's anchors of a Markdown file's headings (lower case, punctuation dropped, spaces to hyphens)."""
    seen: dict[str, int] = {}
    out = set()
    for line in _unfenced(path.read_text(encoding="utf-8")).splitlines():
        m = re.match(r"#{1,6}\s+(.*?)\s*#*\s*$", line)
        if not m:
            continue
        slug = re.sub(r"[^\w\- ]", "", m.group(1).strip().lower()).replace(" ", "-")
        n = seen.get(slug, 0)
        seen[slug] = n + 1
        out.add(slug if n == 0 else f"{slug}-{n}")
    return out


def test_anchors_follow_github():
    page = ROOT / "docs" / "configuration.md"
    assert {"top-level", "network", "fleetshifts", "demandcompose"} <= _anchors(page)


@pytest.mark.parametrize("page", _pages(), ids=lambda p: p.relative_to(ROOT).as_posix())
def test_relative_links_resolve(page: Path):
    bad = []
    for target in _LINK.findall(_prose(page.read_text(encoding="utf-8"))):
        if re.match(r"[a-z][a-z0-9+.-]*:", target, re.IGNORECASE):  # http:, https:, mailto:
            continue
        file, _, fragment = target.partition("#")
        dest = (page.parent / file).resolve() if file else page
        if not dest.exists():
            bad.append(f"{target} (no such file)")
        elif fragment and dest.suffix == ".md" and fragment not in _anchors(dest):
            bad.append(f"{target} (no heading #{fragment} in {dest.relative_to(ROOT)})")
    assert not bad, f"broken links in {page.relative_to(ROOT)}: {bad}"
