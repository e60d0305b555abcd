"""Peak resident memory of the process, step by step, for the benchmark.

Linux keeps the high-water mark of a process's resident memory (``VmHWM`` in
``/proc/self/status``, what ``getrusage`` reports as ``ru_maxrss``) and lets the process
set it back to its current size (``5`` written to ``/proc/self/clear_refs``, Linux 4.0
and later).  So the peak of one step is measured exactly, whatever ran before it in the
process (an earlier, larger row): set back, run the step, read.  Where that is not
possible the peak of a step is the process's peak so far, an upper bound.

:class:`Peaks` does this for a sequence of named steps and also keeps the process's
peak over all of them (and over what ran between them): each set-back first reads
the mark it is about to lose.
"""

from __future__ import annotations

import contextlib
import resource
from collections.abc import Iterator

STATUS = "/proc/self/status"
CLEAR_REFS = "/proc/self/clear_refs"


def _status_mb(field: str) -> float | None:
    """``field`` (``VmHWM``, ``VmRSS``) of ``/proc/self/status`` in MiB, or None."""
    try:
        with open(STATUS) as fh:
            for line in fh:
                if line.startswith(field + ":"):
                    return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return None


def peak_mb() -> float:
    """The process's peak resident memory (MiB) since it started or was last set back."""
    peak = _status_mb("VmHWM")
    if peak is None:
        # Linux reports KiB (macOS bytes, but there the set-back is not possible either).
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return peak


def rss_mb() -> float:
    """The process's resident memory now (MiB); its peak where that is not known."""
    rss = _status_mb("VmRSS")
    return peak_mb() if rss is None else rss


def reset_peak() -> bool:
    """Set the peak back to the memory resident now; False where that is not possible."""
    try:
        with open(CLEAR_REFS, "w") as fh:
            fh.write("5")
    except OSError:
        return False
    return True


class Peaks:
    """Peak resident memory of named steps (MiB), and the process's over all of them.

    Made at the start of what is measured: it sets the peak back then, so that
    :attr:`overall` does not include what the process did before.

    Attributes
    ----------
    steps : dict of str to float
        The peak of each step, by name (a step run twice keeps the larger).
    exact : bool
        The peak could be set back: each step's figure is its own (otherwise the
        process's peak up to the step's end).
    """

    def __init__(self) -> None:
        self.steps: dict[str, float] = {}
        self._overall = 0.0
        self.start_mb = rss_mb()
        self.exact = reset_peak()

    @property
    def overall(self) -> float:
        """The process's peak since this object was made, MiB."""
        return max(self._overall, peak_mb())

    @contextlib.contextmanager
    def step(self, name: str) -> Iterator[None]:
        """Measure the peak of the ``with`` block as step ``name``."""
        self._overall = max(self._overall, peak_mb())
        reset_peak()
        try:
            yield
        finally:
            peak = peak_mb()
            self._overall = max(self._overall, peak)
            self.steps[name] = max(self.steps.get(name, 0.0), peak)
