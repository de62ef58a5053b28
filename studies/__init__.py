"""The studies of gridforming, installed as the package ``gridforming_studies``.

In the repository this is the top-level ``studies/`` folder (``pyproject.toml`` maps it), and each
study also runs as a script from a checkout (``python studies/paper_smib.py``).

A study is a module of this package that declares ``STUDY = "name"`` (the name of
``gridforming study NAME``, a plain string literal at the top level) and ``main(argv) -> int``
(its command line, taking at least ``--out DIR`` and ``--quick``).  :func:`available` finds them
without importing them (a study may be slow to import); modules whose name starts with "_" are
helpers.  A study is thin: its scenarios, measurements, verdicts and report helpers live in the
library (``gridforming.compare``, ``gridforming.paper``), where they are tested and reused.  A
helper module here is imported relatively when the study is imported as a package module and by
name when it runs as a script::

    if __package__:
        from ._helper import x
    else:  # python studies/x.py, or loaded by path
        sys.path.insert(0, str(Path(__file__).resolve().parent))
        from _helper import x
"""

from __future__ import annotations

import re
from importlib import resources

_STUDY = re.compile(r"""^STUDY\s*(?::\s*str\s*)?=\s*(['"])([^'"\n]+)\1\s*(?:#.*)?$""", re.MULTILINE)
_MAIN = re.compile(r"^def main\(", re.MULTILINE)
_DOC = re.compile(r"""\A(?:#[^\n]*\n|\s)*[rRuU]?(\"\"\"|''')\s*(.*?)\s*$""", re.MULTILINE)


def available() -> dict[str, tuple[str, str]]:
    """{study name: (module name, first line of its docstring)}, sorted by name.

    Read from the sources (no study is imported).  Raises ValueError if two modules declare the
    same name or a module declares one without a ``main``.
    """
    out: dict[str, tuple[str, str]] = {}
    for entry in sorted(resources.files(__name__).iterdir(), key=lambda p: p.name):
        if not entry.name.endswith(".py") or entry.name.startswith("_"):
            continue
        src = entry.read_text(encoding="utf-8")
        m = _STUDY.search(src)
        if m is None:
            continue
        mod, name = entry.name[:-3], m.group(2).strip()
        if name in out:
            raise ValueError(f'study "{name}" is declared by two modules: {out[name][0]} and {mod}')
        if _MAIN.search(src) is None:
            raise ValueError(f'study "{name}" (module {mod}): no main(argv) function')
        doc = _DOC.match(src)
        line = doc.group(2).split('"""')[0].split("'''")[0].strip() if doc else ""
        out[name] = (mod, line)
    return dict(sorted(out.items()))
