"""Build the API reference of ``starsplus`` (HTML, from the NumPy-style docstrings) with pdoc.

Usage: ``python docs/build_api.py [OUT_DIR]`` (default ``docs/api``; ``make docs`` runs it). Every
warning pdoc emits (a type annotation it cannot resolve, a module that fails to import, ...) is
printed and makes the exit status 1, so ``tests/test_docs.py`` can fail on it.
"""

from __future__ import annotations

import importlib
import inspect
import sys
import warnings
from pathlib import Path

PACKAGE = "starsplus"


def _fix_namedtuple_constructors(module_names: list[str]) -> None:
    """Point each NamedTuple's generated ``__new__`` at the module that defines the class.

    With ``from __future__ import annotations`` the field types are strings, and pdoc resolves them
    in the namespace of ``__new__``'s module, which for a NamedTuple is a synthetic
    ``namedtuple_<Name>`` one, so ``np.ndarray`` fails to resolve and pdoc warns
    (https://github.com/mitmproxy/pdoc/issues/765). This only changes a ``__module__`` string, in
    this process only; the package is untouched.
    """
    for name in module_names:
        module = importlib.import_module(name)
        for obj in vars(module).values():
            if inspect.isclass(obj) and issubclass(obj, tuple) and hasattr(obj, "_fields"):
                new = obj.__new__  # the class dict holds it as a staticmethod
                if inspect.isfunction(new) and new.__module__.startswith("namedtuple_"):
                    new.__module__ = obj.__module__


def build(out_dir: Path) -> list[str]:
    """Write the HTML reference of every module of the package into ``out_dir``.

    Parameters
    ----------
    out_dir
        Folder for the HTML files (created if missing).

    Returns
    -------
    list of str
        The distinct warnings pdoc or the package's code emitted while building (empty when the
        build is clean).
    """
    import pdoc
    import pdoc.extract
    import pdoc.render

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        names = pdoc.extract.walk_specs([PACKAGE])
        _fix_namedtuple_constructors(names)
        pdoc.render.configure(docformat="numpy", show_source=True)
        pdoc.pdoc(PACKAGE, output_directory=Path(out_dir))
    # pdoc's own warnings, and those raised from the package's code; a library that warns about
    # itself while it is imported is not ours to fix
    ours = tuple(str(Path(str(m.__file__)).resolve().parent) for m in (pdoc, importlib.import_module(PACKAGE)))
    return list(dict.fromkeys(f"{w.category.__name__}: {w.message} ({w.filename}:{w.lineno})"
                              for w in caught if str(Path(w.filename).resolve()).startswith(ours)))


def main(argv: list[str]) -> int:
    """Build into ``argv[0]`` (default ``docs/api``); 1 when pdoc warned, else 0."""
    out = Path(argv[0]) if argv else Path(__file__).resolve().parent / "api"
    problems = build(out)
    for p in problems:
        print(p, file=sys.stderr)
    print(f"API reference: {out / 'index.html'} ({len(problems)} warnings)", file=sys.stderr)
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
