"""The README's generated sections: tables and figures that come from the code, kept in sync by a test.

A generated section sits between ``<!-- generated:NAME -->`` and ``<!-- end:NAME -->``.
``python -m grindfmu.build_tools.readme`` rewrites every section of README.md from :data:`SECTIONS`;
``tests/test_readme.py`` fails when one is stale, so the README cannot drift from the spec. The
findings of Experiment 2 come from :data:`FINDINGS`, a copy of the ``summary.json`` that
``grindfmu experiments`` writes.
"""
from __future__ import annotations

import json
import re
import sys
from collections.abc import Callable
from pathlib import Path

from grindfmu.build_tools.files import write_text
from grindfmu.fmu_src.controller.interface import CONTROLLER
from grindfmu.fmu_src.plant.interface import PLANT
from grindfmu.modeldescription import ports_markdown

README = Path(__file__).resolve().parents[1] / "README.md"
#: the metrics of every run of ``grindfmu experiments`` (its ``summary.json``), from which the README's
#: findings are written; tests/test_readme.py reruns the cases it cites and compares at the stated precision
FINDINGS = Path(__file__).resolve().parent / "data" / "experiments_summary.json"


def _findings() -> str:
    from grindfmu.build_tools.report.experiments_report import readme_findings
    return readme_findings(json.loads(FINDINGS.read_text(encoding="utf-8")))


def _ports(spec) -> Callable[[], str]:
    return lambda: ports_markdown(spec, causality=("input", "output"))


def _parameters(spec) -> Callable[[], str]:
    return lambda: ports_markdown(spec, causality="parameter")


#: section name -> function that writes its Markdown
SECTIONS: dict[str, Callable[[], str]] = {
    "controller-ports": _ports(CONTROLLER),
    "controller-parameters": _parameters(CONTROLLER),
    "plant-ports": _ports(PLANT),
    "plant-parameters": _parameters(PLANT),
    "findings": _findings,
}

_PATTERN = re.compile(r"(<!-- generated:(?P<name>[a-z0-9-]+) -->\n)(?P<body>.*?)(<!-- end:(?P=name) -->)", re.S)


def render(text: str, sections: dict[str, Callable[[], str]] = SECTIONS) -> str:
    """``text`` with every generated section it holds rewritten (unknown names raise KeyError)."""
    return _PATTERN.sub(lambda m: m.group(1) + sections[m.group("name")]() + m.group(4), text)


def section_names(text: str) -> list[str]:
    """The names of the generated sections in ``text``, in order."""
    return [m.group("name") for m in _PATTERN.finditer(text)]


def main(path: str | Path = README) -> int:
    """Rewrite the generated sections of the README in place."""
    path = Path(path)
    write_text(path, render(path.read_text(encoding="utf-8")))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main(*sys.argv[1:]))
