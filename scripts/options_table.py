"""The options table of docs/learning.md, from the config tree (`dirl.learn.config`): each
option's dotted name, default and docstring. `--write` replaces the table in docs/learning.md;
without it the table is printed. tests/test_learn_units.py checks that the docs hold it."""
from __future__ import annotations

import argparse
import ast
import inspect
import re
from dataclasses import fields, is_dataclass
from pathlib import Path

from dirl.learn import config as C

DOC = Path(__file__).resolve().parent.parent / "docs" / "learning.md"
HEADER = "| option | default | what |\n|---|---|---|"


def field_docs(cls) -> dict[str, str]:
    """A dataclass's field docstrings (the string literal right after each field), one line each."""
    body = ast.parse(inspect.getsource(cls)).body[0].body
    out = {}
    for a, b in zip(body, body[1:], strict=False):
        if isinstance(a, ast.AnnAssign) and isinstance(b, ast.Expr) and isinstance(b.value, ast.Constant):
            out[a.target.id] = " ".join(str(b.value.value).split())
    return out


def _default(v) -> str:
    if isinstance(v, tuple):
        return ", ".join(map(str, v)) if v else '""'
    return '""' if v == "" else "none" if v is None else str(v)


def rows(cls=C.TrainConfig, prefix: str = "", obj=None) -> list[str]:
    obj = obj if obj is not None else cls()
    docs = field_docs(cls)
    out = []
    for f in fields(cls):
        v = getattr(obj, f.name)
        if is_dataclass(v):
            out += rows(type(v), f"{prefix}{f.name}.", v)
        else:
            out.append(f"| `{prefix}{f.name}` | {_default(v)} | {docs.get(f.name, '')} |")
    return out


def table() -> str:
    return HEADER + "\n" + "\n".join(rows())


def documented() -> str:
    """The table docs/learning.md holds now."""
    m = re.search(re.escape(HEADER) + r"\n(?:\|.*\n?)*", DOC.read_text())
    return m.group(0).rstrip("\n") if m else ""


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--write", action="store_true")
    if p.parse_args().write:
        DOC.write_text(DOC.read_text().replace(documented(), table()))
    else:
        print(table())


if __name__ == "__main__":
    main()
