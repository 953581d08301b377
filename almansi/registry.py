"""Named choices (constitutive laws, time schemes, linear solvers) resolved by string.

A registry maps a name to an object.  Looking up an unknown name raises
:class:`UnknownName`, whose message lists every valid name and the closest match, so a
misspelled choice in a case file is an error with a hint, never a silent default.
"""
from __future__ import annotations

import difflib


class UnknownName(KeyError):
    """A name that no entry of a registry carries."""

    def __init__(self, kind: str, name: str, valid: list[str]):
        self.kind, self.name, self.valid = kind, name, valid
        close = difflib.get_close_matches(name, valid, n=1)
        hint = f"; did you mean '{close[0]}'?" if close else ""
        super().__init__(f"unknown {kind} '{name}' (valid: {', '.join(valid)}){hint}")

    def __str__(self) -> str:  # KeyError would quote the message
        return self.args[0]


class Registry:
    """An ordered name -> object table for one kind of choice."""

    def __init__(self, kind: str):
        self.kind = kind
        self._items: dict[str, object] = {}

    def register(self, name: str, obj=None):
        """Register ``obj`` under ``name``; usable as a decorator when ``obj`` is None."""
        if obj is None:
            def deco(o):
                self._items[name] = o
                return o
            return deco
        self._items[name] = obj
        return obj

    def get(self, name: str):
        try:
            return self._items[name]
        except KeyError:
            raise UnknownName(self.kind, name, self.names()) from None

    def names(self) -> list[str]:
        return list(self._items)

    def __contains__(self, name: str) -> bool:
        return name in self._items


#: Names a case file may use.  The objects are registered by the modules that
#: implement them; these tuples are the single list of valid names for validation.
CONSTITUTIVE_LAWS = ("almansi", "neo_hookean")
TIME_SCHEMES = ("bdf2", "bdf1")
LINEAR_SOLVERS = ("superlu", "pardiso")
GEOMETRY_MODES = ("predicted", "implicit")
SURFACE_NORMALS = ("upwind", "centered")
STRESS_TRACES = ("transported", "constrained")
FACTOR_PRECISIONS = ("single", "double")
