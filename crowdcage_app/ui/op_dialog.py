"""A dialog asking for some fields of a registered op, built from their kinds and ranges.

``Transform...`` asks for ``translate``, ``rotate`` and ``scale``; the spin boxes take
each field's range and default from the op registry, so the dialog cannot offer a value
the op would refuse.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from PySide6 import QtWidgets

from ..edit.registry import Field, OpSpec

#: Spin boxes show at most this magnitude (a field's range may be unbounded).
SHOWN_LIMIT = 1e6


class OpDialog(QtWidgets.QDialog):
    """Asks for ``names`` of ``spec``'s fields; :meth:`values` gives them as script fields."""

    def __init__(self, spec: OpSpec, names: tuple[str, ...], title: str,
                 parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.setWindowTitle(title)
        self.spec = spec
        form = QtWidgets.QFormLayout(self)
        self._readers: dict[str, Any] = {}
        for name in names:
            f = spec.field(name)
            widget, read = _editor(f)
            label = name.replace("_", " ").capitalize() + (f" ({f.doc})" if f.doc else "")
            form.addRow(label + ":", widget)
            self._readers[name] = read
        buttons = QtWidgets.QDialogButtonBox(QtWidgets.QDialogButtonBox.StandardButton.Ok
                                             | QtWidgets.QDialogButtonBox.StandardButton.Cancel)
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        form.addRow(buttons)

    def values(self) -> dict[str, Any]:
        """The fields as the script would give them."""
        return {name: read() for name, read in self._readers.items()}


def _spin(f: Field, value: float) -> QtWidgets.QDoubleSpinBox:
    box = QtWidgets.QDoubleSpinBox()
    lo, hi = f.range or (-SHOWN_LIMIT, SHOWN_LIMIT)
    if f.kind == "point":          # a point's range bounds each coordinate's magnitude
        lo = -hi
    box.setDecimals(3)
    box.setRange(max(lo, -SHOWN_LIMIT), min(hi, SHOWN_LIMIT))
    box.setValue(value)
    box.setObjectName(f.name)
    return box


def _editor(f: Field) -> tuple[QtWidgets.QWidget, Any]:
    """A widget for field ``f`` and a function reading its value."""
    if f.kind == "number":
        box = _spin(f, float(f.default if f.default is not None else 0.0))
        return box, box.value
    if f.kind == "point":
        default = np.zeros(2) if f.default is None else np.asarray(f.default, dtype=float)
        row = QtWidgets.QWidget()
        layout = QtWidgets.QHBoxLayout(row)
        layout.setContentsMargins(0, 0, 0, 0)
        boxes = [_spin(f, float(v)) for v in default]
        for axis, box in zip("xy", boxes):
            box.setObjectName(f"{f.name}_{axis}")
            layout.addWidget(box)
        return row, lambda: [boxes[0].value(), boxes[1].value()]
    if f.kind == "integer":
        box = QtWidgets.QSpinBox()
        lo, hi = f.range or (-2**31, 2**31 - 1)
        box.setRange(int(max(lo, -2**31)), int(min(hi, 2**31 - 1)))
        box.setValue(int(f.default or 0))
        box.setObjectName(f.name)
        return box, box.value
    if f.kind == "choice":
        box = QtWidgets.QComboBox()
        box.addItems(list(f.choices))
        if f.default is not None:
            box.setCurrentText(f.default)
        box.setObjectName(f.name)
        return box, box.currentText
    if f.kind == "bool":
        box = QtWidgets.QCheckBox()
        box.setChecked(bool(f.default))
        box.setObjectName(f.name)
        return box, box.isChecked
    line = QtWidgets.QLineEdit("" if f.default is None else str(f.default))
    line.setObjectName(f.name)
    return line, lambda: line.text() or None
