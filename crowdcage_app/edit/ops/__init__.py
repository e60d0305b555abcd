"""The edit operations, one module each (or one per family); importing this package
registers them all in :data:`crowdcage_app.edit.registry.OPS`, in this order."""

from . import (cages, drag, tracks, collisions, undo, transform, retime,  # noqa: F401
               obstacles, clone, characters, stitch, follow)
