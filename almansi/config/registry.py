"""Named choices (constitutive laws, time schemes, linear solvers, ...) resolved by string.

:data:`CHOICES` is the one table of valid names, one entry per kind of choice: the case
schema validates its string keys against it, the reference of the case file lists it,
and the modules that implement a choice register their objects under these names only.
An unknown name raises :class:`UnknownName`, whose message lists every valid name and
the closest match, so a misspelled choice in a case file is an error with a hint, never a
silent default.
"""
from __future__ import annotations

from almansi.errors import UnknownName

#: kind -> the valid names, the default first where the case has one.
CHOICES: dict[str, tuple[str, ...]] = {
    "constitutive law": ("almansi", "neo_hookean"),
    "time scheme": ("bdf2", "bdf1"),
    "linear solver": ("superlu", "pardiso"),
    "geometry mode": ("predicted", "implicit"),
    "surface normal": ("upwind", "centered"),
    "stress trace": ("transported", "constrained"),
    "factor precision": ("single", "double"),
    "initial flow": ("rest", "shear"),
    "start shape": ("auto", "circle", "tank_treading"),
    "wall motion": ("steady", "stop", "oscillatory"),
    "sweep mode": ("product", "zip"),
    "steady measure": ("range", "mean"),
}

# Names of the table's rows for the modules that test membership or iterate over them
# (the same tuples, not copies).
CONSTITUTIVE_LAWS = CHOICES["constitutive law"]
TIME_SCHEMES = CHOICES["time scheme"]
LINEAR_SOLVERS = CHOICES["linear solver"]
GEOMETRY_MODES = CHOICES["geometry mode"]
SURFACE_NORMALS = CHOICES["surface normal"]
STRESS_TRACES = CHOICES["stress trace"]
FACTOR_PRECISIONS = CHOICES["factor precision"]
INITIAL_FLOWS = CHOICES["initial flow"]
START_SHAPES = CHOICES["start shape"]
WALL_MOTIONS = CHOICES["wall motion"]
SWEEP_MODES = CHOICES["sweep mode"]


def valid_names(kind: str) -> tuple[str, ...]:
    """The valid names of one kind of choice.

    Parameters
    ----------
    kind : str
        A key of :data:`CHOICES` (``"time scheme"``).

    Returns
    -------
    tuple of str

    Raises
    ------
    KeyError
        If ``kind`` is not a kind of choice (a programming error, not an input error).
    """
    return CHOICES[kind]


def check_name(kind: str, name) -> str:
    """``name`` if it is a valid name of ``kind``.

    Parameters
    ----------
    kind : str
        A key of :data:`CHOICES`.
    name : str
        The name to check.

    Returns
    -------
    str
        ``name``.

    Raises
    ------
    UnknownName
        If ``name`` is not one of the valid names; the message lists them and the closest.
    """
    valid = valid_names(kind)
    if name not in valid:
        raise UnknownName(kind, str(name), list(valid))
    return name


class Registry:
    """An ordered name -> object table for one kind of choice.

    When ``kind`` is a kind of :data:`CHOICES`, only its valid names can be registered,
    so the objects and the names a case may use cannot drift apart.
    """

    def __init__(self, kind: str):
        self.kind = kind
        self._items: dict[str, object] = {}

    def register(self, name: str, obj=None):
        """Register ``obj`` under ``name``; usable as a decorator when ``obj`` is None.

        Raises
        ------
        UnknownName
            If the registry's kind is in :data:`CHOICES` and ``name`` is not a valid name.
        """
        if self.kind in CHOICES:
            check_name(self.kind, name)
        if obj is None:
            def deco(o):
                self._items[name] = o
                return o
            return deco
        self._items[name] = obj
        return obj

    def get(self, name: str):
        """The object registered under ``name``.

        Raises
        ------
        UnknownName
            If no object carries that name; the message lists the registered names.
        """
        try:
            return self._items[name]
        except KeyError:
            raise UnknownName(self.kind, name, self.names()) from None

    def names(self) -> list[str]:
        """The registered names, in registration order."""
        return list(self._items)

    def __contains__(self, name: str) -> bool:
        return name in self._items
