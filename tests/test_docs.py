"""The API reference builds without a warning, and every public name has a docstring.

The docstring check reads the sources with ``ast`` (nothing is imported): every module under
``src/starsplus``, and in each module every public module-level function and class, and every
public method of a public class, that the module itself defines (re-exports are checked where they
are defined). Exempt: names with a leading underscore (dunders included: a class documents its
constructor), numba ``overload`` implementations (typing ``overload`` stubs too) and property
setters/deleters, whose getter carries the docstring.
"""

from __future__ import annotations

import ast
import subprocess
import sys
import warnings
from pathlib import Path
from typing import TypeGuard

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "starsplus"


def _decorator_names(node: ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef) -> set[str]:
    """Last dotted part of each decorator (``@overload(f)`` -> ``overload``, ``@x.setter`` -> ``setter``)."""
    out = set()
    for d in node.decorator_list:
        if isinstance(d, ast.Call):
            d = d.func
        if isinstance(d, ast.Attribute):
            out.add(d.attr)
        elif isinstance(d, ast.Name):
            out.add(d.id)
    return out


def _top_level(body: list[ast.stmt]):
    """Statements of a module body, descending into top-level ``if``/``try`` blocks."""
    for node in body:
        if isinstance(node, ast.If):
            yield from _top_level(node.body + node.orelse)
        elif isinstance(node, ast.Try):
            yield from _top_level(node.body + node.orelse + node.finalbody
                                  + [s for h in node.handlers for s in h.body])
        else:
            yield node


def _needs_doc(node: ast.AST) -> TypeGuard[ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef]:
    return (isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef))
            and not node.name.startswith("_")
            and not _decorator_names(node) & {"overload", "setter", "deleter"})


def missing_docstrings(src: Path = SRC) -> list[str]:
    """``path:line name`` of every module, public function, class or method without a docstring."""
    missing = []
    for path in sorted(src.rglob("*.py")):
        rel = path.relative_to(src.parent).as_posix()
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        if not (ast.get_docstring(tree) or "").strip():
            missing.append(f"{rel}:1 (module)")
        for node in _top_level(tree.body):
            if not _needs_doc(node):
                continue
            if not (ast.get_docstring(node) or "").strip():
                missing.append(f"{rel}:{node.lineno} {node.name}")
            if isinstance(node, ast.ClassDef):
                for item in node.body:
                    if _needs_doc(item) and not (ast.get_docstring(item) or "").strip():
                        missing.append(f"{rel}:{item.lineno} {node.name}.{item.name}")
    return missing


def test_every_public_name_has_a_docstring():
    missing = missing_docstrings()
    assert not missing, f"{len(missing)} public names lack a docstring:\n" + "\n".join(missing)


def test_sources_parse_without_warnings():
    """No invalid escape (``"\\d"``, ``"\\ "``) in a docstring or string: a SyntaxWarning on 3.12+."""
    for path in sorted(SRC.rglob("*.py")):
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            compile(path.read_text(encoding="utf-8"), str(path), "exec")


def test_the_checker_sees_what_it_should(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text('"""Doc."""\n')
    (pkg / "m.py").write_text(
        "from numba.extending import overload\n"
        "def f(x):\n    return x\n"
        "def _g():\n    pass\n"
        "@overload(f)\ndef f_impl(x):\n    pass\n"
        "class C:\n    '''Doc.'''\n    def m(self):\n        pass\n"
        "    def __init__(self):\n        pass\n"
        "    @property\n    def p(self):\n        '''Doc.'''\n"
        "    @p.setter\n    def p(self, v):\n        pass\n"
        "class _D:\n    def m(self):\n        pass\n"
    )
    assert missing_docstrings(pkg) == ["pkg/m.py:1 (module)", "pkg/m.py:2 f", "pkg/m.py:11 C.m"]


@pytest.mark.slow
def test_api_reference_builds_without_warnings(tmp_path):
    """``docs/build_api.py`` (what ``make docs`` runs) renders every module and pdoc warns of nothing."""
    proc = subprocess.run([sys.executable, str(ROOT / "docs" / "build_api.py"), str(tmp_path)],
                          check=False, capture_output=True, text=True, cwd=ROOT, timeout=600)
    assert proc.returncode == 0, f"pdoc warned or failed:\n{proc.stderr[-6000:]}"
    assert "Warn" not in proc.stderr, proc.stderr[-6000:]
    pages = {p.relative_to(tmp_path).with_suffix("").as_posix()
             for p in tmp_path.rglob("*.html") if p.name != "index.html"}
    modules = {p.relative_to(SRC.parent).with_suffix("").as_posix().removesuffix("/__init__")
               for p in SRC.rglob("*.py") if p.name != "__main__.py"}
    assert modules <= pages, f"modules without a page: {sorted(modules - pages)}"


def test_benchmarks_quote_the_committed_paper_report():
    """docs/benchmarks.md's section "The report, quoted" is docs/paper/paper.md as the script quotes
    it (figures and per-cell readings tables left to the report): a report committed without its
    quote, or a quote edited by hand, fails here."""
    proc = subprocess.run([sys.executable, str(ROOT / "docs" / "quote_report.py"), "--check"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr + " (run: python docs/quote_report.py)"
