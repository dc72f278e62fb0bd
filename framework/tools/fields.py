"""``pinrl-train --help-fields SECTION [overrides]``: each field of a config section, documented.

The config dataclasses are the one place the fields, their types, defaults and meanings are
written (each field's docstring is the string literal under it). This reads those docstrings
from the source with :mod:`ast` and prints every field of the group as the overrides compose
it: its type, its value in this config (a preset's value where one is selected) and its doc.
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import textwrap
import typing

from framework.tools.cli import UsageError

SECTIONS = ("robot", "learner", "env", "log", "eval", "starts", "pushes", "run")
"""The groups --help-fields lists; ``run`` is the top level (sim_time, seed, num_seeds, …)."""


def field_docs(cls: type) -> dict[str, str]:
    """Field name → its docstring, for ``cls`` and its dataclass bases (the subclass wins)."""
    docs: dict[str, str] = {}
    for klass in reversed(cls.__mro__):
        if not dataclasses.is_dataclass(klass):
            continue
        try:
            tree = ast.parse(textwrap.dedent(inspect.getsource(klass)))
        except (OSError, TypeError):
            continue
        body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
        for node, after in zip(body, body[1:]):
            if (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)
                    and isinstance(after, ast.Expr) and isinstance(after.value, ast.Constant)
                    and isinstance(after.value.value, str)):  # fmt: skip
                docs[node.target.id] = inspect.cleandoc(after.value.value)
    return docs


def _type_name(tp) -> str:
    """``float``, ``list[float] | None``, … for a field's annotation."""
    if isinstance(tp, str):
        return tp
    return getattr(tp, "__name__", None) if not typing.get_args(tp) else str(tp).replace(
        "typing.", ""
    )  # fmt: skip


def section_lines(cfg, section: str) -> list[str]:
    """The listing of one section of the composed TrainConfig ``cfg``."""
    if section not in SECTIONS:
        raise UsageError(f"--help-fields {section!r} is unknown; allowed: {', '.join(SECTIONS)}")
    node = cfg if section == "run" else getattr(cfg, section)
    cls = type(node)
    docs = field_docs(cls)
    hints = typing.get_type_hints(cls)
    prefix = "" if section == "run" else f"{section}."
    title = f"{section}={node.name}" if section in ("robot", "learner") else section
    where = f"{cls.__module__}.{cls.__qualname__}"
    lines = [f"{title} ({where}); set a field with {prefix}<field>=…", ""]
    for f in dataclasses.fields(cls):
        value = getattr(node, f.name)
        if dataclasses.is_dataclass(value) and section == "run":
            continue  # the sections themselves: --help-fields env, …
        shown = repr(value)
        lines.append(f"{prefix}{f.name}: {_type_name(hints.get(f.name, f.type))} = {shown}")
        doc = docs.get(f.name, "(no docstring)")
        lines += textwrap.wrap(doc, 96, initial_indent="    ", subsequent_indent="    ")
    return lines


def help_fields(argv: list[str]) -> str:
    """The text of ``--help-fields SECTION [overrides]`` (``argv`` without the flag)."""
    from framework.config import compose_train_config

    if not argv or "=" in argv[0]:
        raise UsageError(f"--help-fields needs a section; allowed: {', '.join(SECTIONS)}")
    section, overrides = argv[0], argv[1:]
    if section not in SECTIONS:
        raise UsageError(f"--help-fields {section!r} is unknown; allowed: {', '.join(SECTIONS)}")
    return "\n".join(section_lines(compose_train_config(overrides), section))
