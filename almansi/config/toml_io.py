"""Case files in and out: reading TOML, checking every key, ``--set`` overrides, writing.

Everything is validated before anything runs.  Any problem -- a missing file, a TOML
syntax error, an unknown section or key, a key that has moved, a wrong type, an
impossible value, a particle crossing a wall or overlapping another -- raises
:class:`CaseError` whose message is one line ``<file>: <section.key>: <what is wrong>``,
with the closest valid name when a name is unknown.  The keys, defaults and rules are
those of :mod:`almansi.config.schema`; named choices are checked against
:mod:`almansi.config.registry`.
"""
from __future__ import annotations

import dataclasses
import math
import os
import pathlib
import re
import sys
import typing
import warnings

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover
    import tomli as tomllib

from almansi.config.checks import check_case
from almansi.config.schema import (CASE_FILE, MOVED_KEYS, SECTION_ORDER, SECTIONS, Case,
                                   ParticleConfig)
from almansi.config.accuracy import apply_accuracy, chosen_note, keys_set, unset_chosen
from almansi.config.suspension import expand_suspension, replace_placement, suspension_notes
from almansi.config.values import convert_value, describe_value, unknown_message
from almansi.errors import CaseError

# ----------------------------------------------------------------------------- reading


def input_file(path, default_name: str, kind: str) -> pathlib.Path:
    """The file a path names: the path itself, or ``default_name`` inside a directory.

    Parameters
    ----------
    path : str or os.PathLike
    default_name : str
        The file looked for when ``path`` is a directory (``case.toml``).
    kind : str
        What the file is, for the message (``case``, ``sweep``).

    Returns
    -------
    pathlib.Path

    Raises
    ------
    CaseError
        If the directory has no such file, or the file does not exist.
    """
    path = pathlib.Path(path)
    file = path / default_name if path.is_dir() else path
    if path.is_dir() and not file.is_file():
        raise CaseError(f"{path}: no {default_name} in this directory")
    if not file.exists():
        raise CaseError(f"{file}: no such {kind} file")
    return file


def read_toml(file, source: str | None = None) -> dict:
    """Parse a TOML file, with one-line errors.

    Parameters
    ----------
    file : str or os.PathLike
    source : str, optional
        Name used as the first part of error messages (default: the path).

    Returns
    -------
    dict
        The top-level table.

    Raises
    ------
    CaseError
        If the file cannot be read, is not UTF-8 or is not valid TOML (the message
        gives the line and column).
    """
    file = pathlib.Path(file)
    source = str(file) if source is None else source
    try:
        return tomllib.loads(file.read_bytes().decode("utf-8"))
    except OSError as exc:
        raise CaseError(f"{source}: cannot read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise CaseError(f"{source}: not UTF-8 text") from None
    except tomllib.TOMLDecodeError as exc:
        raise CaseError(f"{source}: {_syntax_message(exc)}") from None


def load_case(path, overrides=()) -> Case:
    """Read and validate a case file.

    Parameters
    ----------
    path : str or os.PathLike
        A ``case.toml`` file, or a directory holding one.
    overrides : sequence of str, optional
        ``section.key=value`` items applied before validation (see :func:`apply_overrides`);
        the case records them (``Case.overrides``).

    Returns
    -------
    Case

    Raises
    ------
    CaseError
        If the file is missing or unreadable, or the case is invalid.
    """
    file = input_file(path, CASE_FILE, "case")
    source = str(file)
    data = read_toml(file, source)
    apply_overrides(data, overrides, source=source)
    return case_from_dict(data, source=source, base_dir=pathlib.Path(os.path.abspath(file)).parent,
                          overrides=overrides)


def _syntax_message(exc: Exception) -> str:
    """``line N, column M: TOML syntax error: <what>`` from a TOML decode error."""
    msg = " ".join(str(exc).split())
    m = re.fullmatch(r"(.*) \(at line (\d+), column (\d+)\)", msg)
    if m:
        return f"line {m[2]}, column {m[3]}: TOML syntax error: {m[1]}"
    m = re.fullmatch(r"(.*) \(at end of document\)", msg)
    if m:
        return f"end of file: TOML syntax error: {m[1]}"
    return f"TOML syntax error: {msg}"


def case_from_dict(d: dict, source: str = "<dict>", base_dir=None, overrides=()) -> Case:
    """Build and validate a :class:`Case` from a parsed TOML table.

    A case with an ``[experimental]`` option set to another value than its default is
    valid, but a :class:`UserWarning` says which and why it is experimental.

    Parameters
    ----------
    d : dict
        Top-level table (section name -> table; ``particles`` -> list of tables).
    source : str, optional
        Name of the origin, used as the first part of error messages.
    base_dir : path-like, optional
        Folder against which ``output.directory`` is resolved (default: current directory).
    overrides : sequence of str, optional
        The ``--set`` items already applied to ``d``, recorded in ``Case.overrides``.

    Returns
    -------
    Case

    Raises
    ------
    CaseError
        On the first problem found.
    """
    if not isinstance(d, dict):
        raise CaseError(f"{source}: expected a table of sections, got {describe_value(d)}")
    for name in d:
        if name not in SECTION_ORDER:
            raise CaseError(f"{source}: {name}: " + unknown_message("section", name,
                                                                    SECTION_ORDER))
    sections = {}
    for name, cls in SECTIONS.items():
        table = d.get(name, {})
        if not isinstance(table, dict):
            raise CaseError(f"{source}: {name}: must be a table [{name}], "
                            f"got {describe_value(table)}")
        sections[name] = _build(cls, table, name, name + ".", source)
    particles = d.get("particles", [])
    if not isinstance(particles, list) or not all(isinstance(p, dict) for p in particles):
        raise CaseError(f"{source}: particles: must be an array of tables [[particles]], "
                        f"got {describe_value(particles)}")
    sections["particles"] = tuple(_build(ParticleConfig, p, f"particles[{i}]",
                                         f"particles[{i}].", source)
                                  for i, p in enumerate(particles))
    sections = expand_suspension(d, sections, source)
    sections = apply_accuracy(d, sections, source)       # [run] accuracy: chosen settings
    base = pathlib.Path.cwd() if base_dir is None else pathlib.Path(base_dir)
    case = Case(**sections, source=source, base_dir=base, overrides=tuple(overrides),
                set_keys=keys_set(d))
    check_case(case)
    for change in case.experimental_changes():
        warnings.warn(f"{source}: experimental option {change}", UserWarning, stacklevel=2)
    return case


def _build(cls, table: dict, where: str, prefix: str, source: str):
    """Instantiate ``cls`` from ``table``, checking keys, types and values."""
    hints = typing.get_type_hints(cls)
    fields = dataclasses.fields(cls)
    names = [f.name for f in fields]
    for key in table:
        if key not in names:
            if prefix + key in MOVED_KEYS:
                new = MOVED_KEYS[prefix + key]
                raise CaseError(f"{source}: {prefix}{key}: has moved to {new} (write it as "
                                f"{new.rpartition('.')[2]} in the [{new.partition('.')[0]}] "
                                "section)")
            raise CaseError(f"{source}: {prefix}{key}: "
                            + unknown_message("key", prefix + key, [prefix + n for n in names]))
    kwargs = {}
    for f in fields:
        key = prefix + f.name
        if f.name not in table:
            if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
                raise CaseError(f"{source}: {key}: missing (required in {where})")
            continue
        try:
            kwargs[f.name] = convert_value(table[f.name], hints[f.name], f.metadata)
        except ValueError as exc:
            raise CaseError(f"{source}: {key}: {exc}") from None
    return cls(**kwargs)


# ----------------------------------------------------------------------------- overrides

def apply_overrides(d: dict, overrides, source: str = "--set") -> dict:
    """Apply ``section.key=value`` items to a parsed case table.

    The value is read as a TOML value (``0.5``, ``[1, 2]``, ``"text"``); anything that is
    not valid TOML is taken as a bare string (``scheme=bdf1``).  Particles are addressed
    by index: ``particles.0.diameter=1.2``; the index one past the end adds a particle.
    Unknown keys are not rejected here but by validation, which names a close match.

    Parameters
    ----------
    d : dict
        Parsed case table; modified in place.
    overrides : iterable of str
        ``section.key=value`` items, applied in order.
    source : str, optional
        Name used as the first part of error messages.

    Returns
    -------
    dict
        ``d`` itself.

    Raises
    ------
    CaseError
        If an item is not of the form ``section.key=value`` or its path cannot be followed.
    """
    for item in overrides:
        key, sep, raw = item.partition("=")
        key = key.strip()
        parts = key.split(".")
        if not sep or len(parts) < 2 or not all(parts):
            raise CaseError(f"{source}: {key or item}: override {item!r} is not of the form "
                            "section.key=value")
        node = d
        for depth, part in enumerate(parts):
            last = depth == len(parts) - 1
            where = ".".join(parts[:depth])
            if isinstance(node, list):
                if not part.isdigit() or int(part) > len(node):
                    raise CaseError(f"{source}: {key}: override {item!r}: no item {part} in "
                                    f"'{where}' (it has {len(node)})")
                if int(part) == len(node):
                    node.append({})
                part = int(part)
            elif not isinstance(node, dict):
                raise CaseError(f"{source}: {key}: override {item!r}: '{where}' is not a table")
            if last:
                node[part] = _parse_value(raw.strip())
            else:
                if isinstance(node, dict) and part not in node:
                    node[part] = [] if parts[depth + 1].isdigit() else {}
                node = node[part]
    return d


def override_case(case: Case, overrides) -> Case:
    """A copy of ``case`` with ``section.key=value`` overrides applied and validated.

    Parameters
    ----------
    case : Case
    overrides : iterable of str
        As for :func:`apply_overrides`.

    Returns
    -------
    Case
        A new case with the same ``source`` and ``base_dir``; its ``overrides`` are those
        of ``case`` followed by these.

    Raises
    ------
    CaseError
        If an override is malformed or makes the case invalid.
    """
    overrides = tuple(overrides)
    d = replace_placement(tomllib.loads(case_to_toml(case)), case, overrides)
    unset_chosen(d, case)              # what a run.accuracy chose may be chosen again
    apply_overrides(d, overrides, source=case.source)
    return case_from_dict(d, source=case.source, base_dir=case.base_dir,
                          overrides=case.overrides + overrides)


def _parse_value(raw: str):
    """A TOML value, or ``raw`` itself when it is not one."""
    try:
        return tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        return raw


# ----------------------------------------------------------------------------- writing

def case_to_toml(case: Case) -> str:
    """Write a case as TOML, every key explicit (``None`` values are left out).

    The ``--set`` overrides the case was built with and its experimental options, if
    any, head the text as comment lines.

    Parameters
    ----------
    case : Case

    Returns
    -------
    str
        TOML text that :func:`load_case` reads back into an equal case.
    """
    notes = case_notes(case)
    blocks = ["".join(f"# {line}\n" for line in notes)] if notes else []
    for name in SECTION_ORDER:
        if name == "particles":
            for p in case.particles:
                blocks.append(_table("[[particles]]", p))
        elif name == "run":
            if case.run.accuracy is not None:      # no [run] block without a request
                as_run = dataclasses.replace(case.run, choose=False)   # the keys as run
                blocks.append("".join(f"# {line}\n" for line in chosen_note(case))
                              + _table("[run]", as_run))
        elif name == "suspension":
            if case.suspension is not None:
                blocks.append("".join(f"# {line}\n" for line in suspension_notes(case)))
        else:
            block = _table(f"[{name}]", getattr(case, name))
            if name == "solver" and case.solver.newton_tol is None:
                block += (f"# newton_tol unset: {case.newton_tolerance():g} "
                          "(0.01 x time.tol, at most 1e-5)\n")
            blocks.append(block)
    return "\n".join(blocks)


def case_notes(case: Case) -> list[str]:
    """What a record of a run should say about how its case was made: the ``--set``
    overrides and the experimental options in use, one line each.

    Parameters
    ----------
    case : Case

    Returns
    -------
    list of str
        Empty for a case from its file alone with only default experimental options.
    """
    notes = []
    if case.overrides:
        notes.append("--set overrides: " + " ".join(case.overrides))
    notes += ["experimental option " + c for c in case.experimental_changes()]
    return notes


def _table(header: str, obj) -> str:
    lines = [header]
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if value is not None:
            lines.append(f"{f.name} = {toml_value(value)}")
    return "\n".join(lines) + "\n"


def toml_value(value) -> str:
    """One TOML value for the types a case holds.

    Parameters
    ----------
    value : bool, int, float, str, list or tuple of those

    Returns
    -------
    str
        The value as TOML writes it (floats with ``repr``, so they read back exactly).

    Raises
    ------
    TypeError
        For a type TOML values of a case do not have.
    """
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            return {math.inf: "inf", -math.inf: "-inf"}.get(value, "nan")
        return repr(value)
    if isinstance(value, str):
        return _toml_string(value)
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_value(v) for v in value) + "]"
    raise TypeError(f"cannot write {type(value).__name__} as TOML")


_ESCAPES = {'"': '\\"', "\\": "\\\\", "\b": "\\b", "\t": "\\t", "\n": "\\n", "\f": "\\f",
            "\r": "\\r"}


def _toml_string(s: str) -> str:
    """A TOML basic string, escaping quotes, backslashes and control characters."""
    out = []
    for ch in s:
        if ch in _ESCAPES:
            out.append(_ESCAPES[ch])
        elif ord(ch) < 0x20 or ord(ch) == 0x7F:
            out.append(f"\\u{ord(ch):04x}")
        else:
            out.append(ch)
    return '"' + "".join(out) + '"'
