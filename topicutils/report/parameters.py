"""A notebook's parameters: the names and types its ``parameters`` cell declares, checked
where they are given (``topicutils.report.execute``) and where they arrive (the notebook).

A ``parameters`` cell declares each name with its type, ``SEED: int = 0  # what it sets``.
Papermill injects the values it is given after that cell as they are, so ``-p SEED abc``
would reach the notebook as a string; :func:`check_namespace`, called by every notebook
in the cell after its parameters, refuses it there with a message that names it.
"""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Any

#: The types a parameters cell may declare, by the name it writes.
TYPES = {"bool": bool, "int": int, "float": float, "str": str}


def declared_parameters(source: Path) -> dict[str, type]:
    """The names and types a notebook's ``parameters`` cell declares (``NAME: type = value``)."""
    import jupytext  # only where sources are read, not in every notebook's kernel

    cell = next(c for c in jupytext.read(source).cells if "parameters" in c.metadata.get("tags", []))
    return {node.target.id: TYPES.get(ast.unparse(node.annotation), object)
            for node in ast.parse(cell.source).body if isinstance(node, ast.AnnAssign)}


def type_problem(name: str, kind: type, value: Any) -> str | None:
    """What is wrong with ``value`` for a parameter declared of type ``kind`` (an int passes
    for a float, a bool passes for no number), or None."""
    number = isinstance(value, int) and not isinstance(value, bool)
    fits = (isinstance(value, kind) and not (kind is int and isinstance(value, bool))) or (kind is float and number)
    if kind is object or fits:
        return None
    return (f"parameter {name} must be of type {kind.__name__}, not {type(value).__name__} {value!r} "
            f"(e.g. papermill -p {name} {_example(kind)})")


def _example(kind: type) -> str:
    return {bool: "True", int: "3", float: "0.5", str: "text"}[kind]


def check_given(sources: list[Path], parameters: dict[str, Any]) -> None:
    """Raise ValueError naming the parameter if ``parameters`` gives one that none of the
    notebooks declares, or to a notebook a value of another type than it declares."""
    declared = {source: declared_parameters(source) for source in sources}
    for name, value in parameters.items():
        if not any(name in names for names in declared.values()):
            known = sorted({n for names in declared.values() for n in names})
            raise ValueError(f"no notebook has a parameter {name!r}; they declare {known}")
        for source in (s for s, names in declared.items() if name in names):
            problem = type_problem(name, declared[source][name], value)
            if problem:
                raise ValueError(f"{source.name}: {problem}")


def check_namespace(namespace: dict[str, Any]) -> None:
    """Raise TypeError naming the parameter if a notebook's parameter (a name its
    ``parameters`` cell annotates with a type of :data:`TYPES`) holds a value of another
    type: what papermill injected. Call it as ``check_namespace(globals())``."""
    for name, kind in namespace.get("__annotations__", {}).items():
        if kind in TYPES.values() and name in namespace:
            problem = type_problem(name, kind, namespace[name])
            if problem:
                raise TypeError(f"this notebook's {problem}")
