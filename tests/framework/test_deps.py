"""The import-graph report: cycles and imports against the layering, on a small tree."""

from __future__ import annotations

from framework.tools import deps


def test_cycles_and_layering_violations_are_found(tmp_path):
    files = {
        "framework/__init__.py": "",
        "framework/core_a.py": "import framework.core_b\n",
        "framework/core_b.py": "def f():\n    from framework import core_a\n"
        "    import learners.x\n",
        "framework/tools/__init__.py": "",
        "framework/tools/t.py": "import numpy\n",
        "learners/__init__.py": "",
        "learners/x.py": "from framework.tools import t\n",
        "robots/__init__.py": "",
        "robots/r.py": "import framework.core_a\n",
        "robots/typed.py": "from typing import TYPE_CHECKING\n"
        "if TYPE_CHECKING:\n    import learners.x\n",
    }
    for name, text in files.items():
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / name).write_text(text)
    g = deps.graph(tmp_path)
    assert g["framework.core_b"] == {"framework.core_a": True, "learners.x": True}  # lazy
    assert g["robots.typed"] == {"learners.x": False}  # a type-only import counts, at top level
    assert deps.cycles(g) == [["framework.core_a", "framework.core_b"]]
    bad = {(s, d) for s, d, _ in deps.violations(g)}
    assert bad == {("framework.core_b", "learners.x"), ("learners.x", "framework.tools.t"),
                   ("learners.x", "framework.tools"), ("robots.typed", "learners.x")}  # fmt: skip


def test_pinrl_has_no_import_cycle_and_keeps_its_layers(capsys):
    """tools → ecosystem → control → core, plugins → core, type-only imports included: the
    repository's own graph is clean."""
    assert deps.main([]) == 0, capsys.readouterr().out
