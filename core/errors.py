"""Errors as data: what is wrong (the setting, its value, its limit), worded by each front end.

Below the application layer a message names no command-line flag or panel control. Where it
names a setting it writes ``$field`` (``"choose a higher $eigen"``), a neutral name of
:data:`FIELDS`; ``str(exc)`` reads it as that name (the Python API's keyword), the CLI as its
flag (``--eigen``), the panel as its control. The error also carries ``field``, ``value`` and
``limit`` (a bound) or ``allowed`` (the choices), for a front end that phrases its own line.
"""

from __future__ import annotations

from collections.abc import Mapping
from string import Template
from typing import Any

__all__ = ["FIELDS", "InputError", "Phrased", "SolverError", "worded"]

#: the neutral setting names a message may name (``$name``), and what each is
FIELDS: dict[str, str] = {
    "k": "number of eigenpairs solved",
    "eigen": "eigenfunction index (0 = lowest)",
    "order": "finite-element order (1 or 2)",
    "holonomy": "the class as 0/1 holonomies around the generators",
    "flip": "the class as the names of the loops whose holonomy is -1",
    "phases": "a character's phases (turns), one per free generator of H_1",
    "roots": "a character's roots of unity, one per torsion factor of H_1",
    "phi": "the level of the harmonic cut (mod 1)",
    "generator": "the index of a generator of H^1(M;Z2)",
    "domain": "what is meshed: the solid, or the complement in a box or ball",
    "mesher": "the tetrahedral mesher (auto, gmsh, tetwild)",
    "solver": "the eigensolver",
    "crossings": "how near-crossings of the zero set are decided (resolve, raw)",
}


class _Names(dict):
    """A field's front-end name, or the field itself where the front end has none; a ``$word``
    that is no field (a ``$`` in a file name) is left as it is."""

    def __missing__(self, key: str) -> str:
        if key in FIELDS:
            return key
        raise KeyError(key)


def worded(template: str, names: Mapping[str, str] | None = None) -> str:
    """``template`` with every ``$field`` of :data:`FIELDS` replaced by ``names[field]`` (else
    the field's own name)."""
    return Template(template).safe_substitute(_Names(names or {}))


class Phrased(Exception):
    """An error whose message is a template over :data:`FIELDS` and that carries its data:
    ``field`` (the setting), ``value`` (what was given), ``limit`` (a bound) and ``allowed``
    (the choices). ``str()`` is the neutral wording; :meth:`worded` a front end's."""

    def __init__(self, template: str = "", *, field: str | None = None, value: Any = None,
                 limit: Any = None, allowed: Any = None) -> None:
        super().__init__(worded(template))
        self.template = template
        self.field, self.value, self.limit, self.allowed = field, value, limit, allowed

    def worded(self, names: Mapping[str, str] | None = None) -> str:
        """The message with each field named as ``names`` (field → a front end's word)."""
        return worded(self.template, names)

    def data(self) -> dict[str, Any]:
        """``{"field", "value", "limit", "allowed", "template"}``: those that are set."""
        out = {"field": self.field, "value": self.value, "limit": self.limit,
               "allowed": self.allowed}
        out = {key: v for key, v in out.items() if v is not None}
        if out or self.template != str(self):
            out["template"] = self.template
        return out


class InputError(Phrased, ValueError):
    """A setting's value cannot be used here (a ValueError; the CLI exits with code 2)."""


class SolverError(Phrased, RuntimeError):
    """An eigensolver failed on this problem; the message says which setting to change."""
