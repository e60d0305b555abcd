"""The parameters panel: spin boxes bound to the session's :class:`EditParams`.

Each field writes straight into ``session.params`` when it changes: parameters are
tool settings, not scene data, so they are not undoable.  The panel reads them back
with :meth:`ParamsPanel.set_params` when another scene (session) is opened.
"""

from __future__ import annotations

from PySide6 import QtCore, QtWidgets

from ..edit.params import EditParams

HISTORY_STEPS, HISTORY_MB = "Undo steps", "Undo memory (MB)"
# (label, getter, setter, minimum, maximum, step, decimals, tooltip); decimals 0 = int.
_FIELDS = (
    ("Cage margin (m)", lambda p: p.margin, lambda p, v: setattr(p, "margin", v),
     0.05, 50.0, 0.1, 2, "Clearance between the enclosed paths and a new spatial cage"),
    ("Max vertices", lambda p: p.max_vertices, lambda p, v: setattr(p, "max_vertices", int(v)),
     4, 400, 1, 0, "Boundary vertices of a new cage"),
    ("Edge ratio min", lambda p: p.edge_ratio[0],
     lambda p, v: setattr(p, "edge_ratio", (v, p.edge_ratio[1])),
     0.01, 1.0, 0.05, 2, "Spatial snapback: shortest edge length over its rest length"),
    ("Edge ratio max", lambda p: p.edge_ratio[1],
     lambda p, v: setattr(p, "edge_ratio", (p.edge_ratio[0], v)),
     1.0, 100.0, 0.1, 2, "Spatial snapback: longest edge length over its rest length"),
    ("Interval ratio min", lambda p: p.interval_ratio[0],
     lambda p, v: setattr(p, "interval_ratio", (v, p.interval_ratio[1])),
     0.01, 1.0, 0.05, 2, "Temporal snapback: shortest time interval over its rest value"),
    ("Interval ratio max", lambda p: p.interval_ratio[1],
     lambda p, v: setattr(p, "interval_ratio", (p.interval_ratio[0], v)),
     1.0, 100.0, 0.1, 2, "Temporal snapback: longest time interval over its rest value"),
    ("Weight: handles", lambda p: p.weights["c"], lambda p, v: p.weights.__setitem__("c", v),
     0.0, 1e4, 10.0, 1, "w_c of eq. (5): how firmly handles are followed"),
    ("Weight: motion", lambda p: p.weights["m"], lambda p, v: p.weights.__setitem__("m", v),
     0.0, 1e4, 5.0, 1, "w_m of eq. (5): keep interactions (eq. 1)"),
    ("Weight: distance", lambda p: p.weights["b"], lambda p, v: p.weights.__setitem__("b", v),
     0.0, 1e4, 5.0, 1, "w_b of eq. (5): keep distances between interacting characters"),
    ("Padding depth (m)", lambda p: p.padding_depth or 0.0,
     lambda p, v: setattr(p, "padding_depth", v or None),
     0.0, 1e3, 0.5, 2, "How far into each path the edit fades in; 0: half of each path"),
    ("Collision radius (m)", lambda p: p.collision_radius,
     lambda p, v: setattr(p, "collision_radius", v),
     0.05, 10.0, 0.05, 2, "Characters closer than this collide"),
    ("Push alone up to (m)", lambda p: p.collision_max_push,
     lambda p, v: setattr(p, "collision_max_push", v), 0.0, 100.0, 0.25, 2,
     "auto collision strategy: when pushing in space alone clears every collision with no "
     "path moved farther than this, nobody waits"),
    ("Waiting cost (per s)", lambda p: p.collision_wait_cost,
     lambda p, v: setattr(p, "collision_wait_cost", v), 0.01, 100.0, 0.25, 2,
     "auto collision strategy, when walkers plan pace and lanes: the price of a second of "
     "waiting, against 1 for a metre of side-step; higher: more side-steps, less waiting"),
    (HISTORY_STEPS, lambda p: p.history_steps, lambda p, v: setattr(p, "history_steps", int(v)),
     1, 10000, 10, 0, "Undo steps kept; the oldest go first"),
    (HISTORY_MB, lambda p: p.history_mb, lambda p, v: setattr(p, "history_mb", float(v)),
     1, 1e6, 256, 0, "Memory the undo steps may hold beyond the scene; the oldest go first"),
)

# Fields whose minimum stands for "automatic": shown as this text instead of the number.
_AUTOMATIC = {"Padding depth (m)": "half of each path"}

STRATEGY, DRAG_MODEL = "Collision strategy", "Drag model"
# (label, EditParams attribute, ((value, text shown), ...), tooltip)
_CHOICES = (
    (STRATEGY, "collision_strategy",
     (("auto", "auto: walkers may wait"), ("spatial", "spatial: keep timing"),
      ("temporal", "temporal: time warps")), "How Resolve Collisions parts characters"),
    (DRAG_MODEL, "drag_model",
     (("landing", "landing: handles land"), ("paper", "paper: soft handles")),
     "landing: handles and pins are hard, every preview keeps the ratio range and the "
     "release keeps it; paper: section 5 as published, the release snaps back"),
)


class ParamsPanel(QtWidgets.QWidget):
    """A form of the editing parameters; ``changed(label)`` after the user edits one."""

    changed = QtCore.Signal(str)

    def __init__(self, params: EditParams, parent: QtWidgets.QWidget | None = None) -> None:
        super().__init__(parent)
        self.params = params
        layout = QtWidgets.QFormLayout(self)
        layout.setFieldGrowthPolicy(QtWidgets.QFormLayout.FieldGrowthPolicy.FieldsStayAtSizeHint)
        self.boxes: dict[str, QtWidgets.QAbstractSpinBox] = {}
        for label, _, setter, lo, hi, step, decimals, tip in _FIELDS:
            box = QtWidgets.QSpinBox() if decimals == 0 else QtWidgets.QDoubleSpinBox()
            if decimals:
                box.setDecimals(decimals)
            box.setRange(lo, hi)
            box.setSingleStep(step)
            box.setToolTip(tip)
            box.setKeyboardTracking(False)
            if label in _AUTOMATIC:
                box.setSpecialValueText(_AUTOMATIC[label])
            box.valueChanged.connect(lambda v, s=setter, name=label: self._set(s, name, v))
            layout.addRow(label, box)
            self.boxes[label] = box
        self.choices: dict[str, QtWidgets.QComboBox] = {}
        for label, attribute, values, tip in _CHOICES:
            box = QtWidgets.QComboBox()
            for value, text in values:
                box.addItem(text, value)
            box.setToolTip(tip)
            box.currentIndexChanged.connect(
                lambda index, b=box, a=attribute, name=label: self._choose(b, a, name))
            layout.addRow(label, box)
            self.choices[label] = box
        self.strategy = self.choices[STRATEGY]
        self.set_params(params)

    def set_params(self, params: EditParams) -> None:
        """Show (and from now on edit) ``params``."""
        self.params = params
        for label, getter, *_ in _FIELDS:
            box = self.boxes[label]
            box.blockSignals(True)
            box.setValue(getter(params))
            box.blockSignals(False)
        for label, attribute, *_ in _CHOICES:
            box = self.choices[label]
            box.blockSignals(True)
            box.setCurrentIndex(box.findData(getattr(params, attribute)))
            box.blockSignals(False)

    def _set(self, setter, label: str, value) -> None:
        setter(self.params, value)
        self.changed.emit(label)

    def _choose(self, box: QtWidgets.QComboBox, attribute: str, label: str) -> None:
        setattr(self.params, attribute, box.currentData())
        self.changed.emit(label)
