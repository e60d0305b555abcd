"""CrowdCage: cage-based editing of large crowd animations.

The method is Kim, Seol, Kwon and Lee, "Interactive Manipulation of Large-Scale
Crowd Animation", ACM TOG 33(4), 2014.  Layers (see ``DESIGN.md``): ``scene``,
``geometry``, ``solve``, ``motion`` and ``edit`` are headless; only ``ui`` imports Qt.

Importing the package puts BLAS on one thread (:mod:`crowdcage_app.threads` says why).
"""

from .threads import use_one_blas_thread

__version__ = "0.1.0"

use_one_blas_thread()
