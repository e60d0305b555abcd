"""The one definition of every edit operation: its fields, its prepare step, its menu entries.

An operation is an :class:`OpSpec`: the script fields it takes (names, kinds, ranges,
defaults), ``prepare(session, **arguments) -> Prepared``, which computes the edit and
changes nothing (the session commits it as one undo step), and how the editor offers it
(:class:`MenuEntry`: text, keys, what must be selected, which fields a dialog asks for).
The edit-script parser (:mod:`.script`), :meth:`EditSession.run`, the editor's script
runner, its menus and its shortcuts all read :data:`OPS`, so an operation is one module
that calls :func:`register` (the modules are listed in :mod:`.ops`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ..scene.limits import InputError

#: What a field holds; :meth:`Field.parse` checks and converts each.
KINDS = ("cage", "cages", "new_id", "points", "point", "number", "integer", "bool", "choice",
         "text", "path", "json")
#: Vertices a polygon or polyline field may have.
MAX_POINTS = 100_000


@dataclass(frozen=True)
class Field:
    """One field of a script op.

    Attributes
    ----------
    name : str
        The script's field name (the contract: scripts keep working).
    kind : str
        One of :data:`KINDS`.
    required : bool
    default : Any
        The value when the field is absent; None lets the op use the session's parameter.
    range : (float, float), optional
        Inclusive bounds of a number or integer (``inf`` allowed as a bound); for
        points, ``range[1]`` bounds every coordinate's magnitude.
    choices : tuple of str
        The allowed values of a ``choice``.
    keyword : str, optional
        The argument name of ``prepare`` (default: ``name``).
    doc : str
        One line for the README's table and the editor's dialog.
    """

    name: str
    kind: str
    required: bool = False
    default: Any = None
    range: tuple[float, float] | None = None
    choices: tuple[str, ...] = ()
    keyword: str | None = None
    doc: str = ""

    @property
    def argument(self) -> str:
        return self.keyword or self.name

    def parse(self, value: Any) -> Any:
        """``value`` checked and converted; :class:`InputError` naming the field and its range."""
        if value is None and not self.required:
            return None
        check = _PARSERS[self.kind]
        return check(self, value)

    def fail(self, what: str, value: Any) -> InputError:
        shown = repr(value)
        return InputError(f"{self.name}: {what}, got {shown if len(shown) <= 60 else shown[:57] + '...'}")


def _number(f: Field, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise f.fail("must be a number", value)
    x = float(value)
    lo, hi = f.range or (-np.inf, np.inf)
    if not lo <= x <= hi:      # NaN fails too; inf passes only an infinite bound
        raise f.fail(f"must be a number in [{lo:g}, {hi:g}]", value)
    return x


def _integer(f: Field, value: Any) -> int:
    lo, hi = f.range or (-np.inf, np.inf)
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise f.fail(f"must be an integer in [{lo:g}, {hi:g}]", value)
    return int(value)


def _points(f: Field, value: Any) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise f.fail("must be a list of [x, y] points", value) from None
    if array.ndim != 2 or array.shape[1] != 2 or not 1 <= len(array) <= MAX_POINTS:
        raise f.fail(f"must be a list of 1 to {MAX_POINTS:,} [x, y] points", value)
    if not np.isfinite(array).all():
        raise f.fail("coordinates must be finite", value)
    # Without a range the op checks its bounds itself (lassos: metres, or seconds and rows).
    if f.range is not None and not (np.abs(array) <= f.range[1]).all():
        raise f.fail(f"coordinates must lie within +-{f.range[1]:g}", value)
    return array


def _point(f: Field, value: Any) -> np.ndarray:
    array = _points(f, [value]) if np.ndim(value) == 1 else None
    if array is None:
        raise f.fail("must be one [x, y] point", value)
    return array[0]


def _choice(f: Field, value: Any) -> str:
    if value not in f.choices:
        raise f.fail(f"must be one of {', '.join(f.choices)}", value)
    return value


def _text(f: Field, value: Any) -> str:
    if not isinstance(value, str) or not value:
        raise f.fail("must be a non-empty string", value)
    return value


def _cages(f: Field, value: Any) -> list[str]:
    if not isinstance(value, list) or not value or not all(isinstance(v, str) for v in value):
        raise f.fail("must be a list of cage ids", value)
    return list(value)


def _bool(f: Field, value: Any) -> bool:
    if not isinstance(value, bool):
        raise f.fail("must be true or false", value)
    return value


_PARSERS: dict[str, Callable[[Field, Any], Any]] = {
    "cage": _text, "new_id": _text, "text": _text, "path": _text, "cages": _cages,
    "points": _points, "point": _point, "number": _number, "integer": _integer,
    "bool": _bool, "choice": _choice, "json": lambda f, v: v,
}


@dataclass(frozen=True)
class MenuEntry:
    """How the editor offers an operation.

    Attributes
    ----------
    name : str
        The action's name (shortcuts and tests refer to it).
    text, menu : str
        Menu text (``&`` marks the mnemonic) and its top-level menu.
    keys : tuple of str
    tip : str
    submenu : str, optional
        The submenu of ``menu`` it sits in.
    selection : str
        What must be selected, and which field it fills: ``"none"``, ``"cage"`` (one
        cage -> ``cage``), ``"each"`` (every selected cage, one op each -> ``cage``),
        ``"two"`` (exactly two -> ``cages``), ``"several"`` (two or more -> ``cages``),
        ``"from_to"`` (exactly two, in the order they were selected -> ``from``, ``to``).
    fixed : dict
        Field values the entry sets (``{"keep": "merged"}``).
    ask : tuple of str
        Fields a dialog asks for before the op runs (from their kinds and ranges).
    toolbar : bool
    """

    name: str
    text: str
    menu: str
    keys: tuple[str, ...] = ()
    tip: str = ""
    submenu: str | None = None
    selection: str = "none"
    fixed: dict[str, Any] = field(default_factory=dict)
    ask: tuple[str, ...] = ()
    toolbar: bool = False


@dataclass(frozen=True)
class OpSpec:
    """One edit operation.

    Attributes
    ----------
    name : str
        The script's ``op``.
    fields : tuple of Field
    doc : str
        What it does, one line (the README's table).
    prepare : callable, optional
        ``prepare(session, **arguments) -> Prepared``: computes and changes nothing.
        Committing it is one undo step.
    apply : callable, optional
        ``apply(session, **arguments) -> result`` for operations that are not one
        prepared step (drag, release, undo, redo).
    job : bool
        The editor prepares it on a worker thread, with progress and Cancel.
    cancellable : bool
        ``prepare`` takes ``cancel`` (a callable, true once the user cancelled).
    gesture : bool
        A drag gesture op: the editor's script runner plays it through the drag
        controller, as the mouse would.
    selects : callable, optional
        ``selects(result) -> list of cage ids`` the editor selects afterwards.
    summary : callable, optional
        ``summary(result) -> str`` for the status line.
    menus : tuple of MenuEntry
    label : str, optional
        What the editor calls it in messages (default: the name with spaces).
    """

    name: str
    fields: tuple[Field, ...]
    doc: str
    prepare: Callable[..., Any] | None = None
    apply: Callable[..., Any] | None = None
    job: bool = True
    cancellable: bool = False
    gesture: bool = False
    selects: Callable[[Any], list[str]] | None = None
    summary: Callable[[Any], str] | None = None
    menus: tuple[MenuEntry, ...] = ()
    label: str = ""

    def __post_init__(self) -> None:
        if (self.prepare is None) == (self.apply is None):
            raise ValueError(f"op {self.name!r}: give exactly one of prepare and apply")
        unknown = [f.kind for f in self.fields if f.kind not in KINDS]
        if unknown:
            raise ValueError(f"op {self.name!r}: unknown field kind {unknown[0]!r}")
        arguments = [f.argument for f in self.fields]
        if len(set(arguments)) != len(arguments):
            raise ValueError(f"op {self.name!r}: two fields give the same argument")

    @property
    def what(self) -> str:
        """The op in messages: ``"resolve collisions"``."""
        return self.label or self.name.replace("_", " ")

    @property
    def required(self) -> tuple[str, ...]:
        return tuple(f.name for f in self.fields if f.required)

    def field(self, name: str) -> Field:
        return next(f for f in self.fields if f.name == name)

    def arguments(self, op: dict[str, Any]) -> dict[str, Any]:
        """The keyword arguments of ``prepare`` / ``apply`` from a script op's fields.

        Fields the op does not know are ignored (scripts may carry notes); a missing
        required field or a value out of its range raises :class:`InputError`.
        """
        out = {}
        for f in self.fields:
            if f.name not in op:
                if f.required:
                    raise InputError(f"missing field {f.name!r}")
                if f.default is not None:
                    out[f.argument] = f.default
                continue
            value = f.parse(op[f.name])
            out[f.argument] = f.default if value is None else value
        return out

    def run(self, session: Any, op: dict[str, Any], cancel: Callable[[], bool] | None = None
            ) -> Any:
        """Apply the op to ``session`` (one undo step); returns its result."""
        arguments = self.arguments(op)
        if self.apply is not None:
            return self.apply(session, **arguments)
        if self.cancellable and cancel is not None:
            arguments["cancel"] = cancel
        return session.commit(self.prepare(session, **arguments))


#: Every operation by name, in the order they were registered.
OPS: dict[str, OpSpec] = {}


def register(spec: OpSpec) -> OpSpec:
    """Add ``spec`` to :data:`OPS` (an op name or menu entry is defined once)."""
    if spec.name in OPS:
        raise ValueError(f"op {spec.name!r} is registered twice")
    taken = {m.name for s in OPS.values() for m in s.menus}
    again = [m.name for m in spec.menus if m.name in taken]
    if again:
        raise ValueError(f"menu entry {again[0]!r} is registered twice")
    OPS[spec.name] = spec
    return spec


def operations() -> dict[str, OpSpec]:
    """:data:`OPS` with every operation module loaded."""
    from . import ops  # noqa: F401 - registers the operations

    return OPS


def menu_entry(name: str) -> tuple[OpSpec, MenuEntry]:
    """The op and menu entry called ``name``."""
    for spec in operations().values():
        for entry in spec.menus:
            if entry.name == name:
                return spec, entry
    raise KeyError(name)
