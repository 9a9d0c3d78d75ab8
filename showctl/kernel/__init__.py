"""Compiled kernels (numba) of the closed loop and the streaming metrics.

The numpy code in :mod:`showctl.control.law`, :mod:`showctl.control.safety` and
:mod:`showctl.sim.metrics` is the reference; the kernels here compute the same numbers (tests
hold them to 1e-9) with per-drone and per-pair loops compiled by numba, so a simulation step
costs arithmetic, not Python calls.

The switch: ``SHOWCTL_KERNEL=numpy`` or ``SHOWCTL_KERNEL=numba`` in the environment, read at
each call of :func:`kernel_name`; the default is ``numba`` when it can be imported and ``numpy``
otherwise (numba is an optional speed-up, never required). Compiled functions use
``cache=True``: the first run on a machine compiles them (a few seconds, see
``docs/performance.md``) and writes the cache beside the sources; later runs load it.

* :mod:`showctl.kernel.law`: the law (consensus over the CSR graph, APF pairs, tangential term,
  saturation) for one tick (what ``fly`` and the numpy-plant loops call).
* :mod:`showctl.kernel.metrics`: the per-frame metrics (chord closest approach of the listed
  pairs, formation and tracking figures, control effort, the exact diameter).
* :mod:`showctl.kernel.pairs`: pairs within a radius on a cell grid (Verlet-list rebuilds,
  preflight's static checks).
* :mod:`showctl.kernel.reference`: the show's reference sampled in blocks.
* :mod:`showctl.kernel.loop`: ``simulate``'s ticks, thousands per call (reference, law, exact
  double integrator, streaming metrics, one pair list for the law and the monitor), handing
  back to Python only for rare events (a grid too sparse for cells, a non-finite state, a full
  buffer of close pairs).

* :mod:`showctl.kernel.barrier`: the barrier safety filter of :mod:`showctl.control.safety`
  with its predicted paths, boxes, candidate pairs and chord test compiled in numpy's order of
  operations (its choices ride the safety boundary: the tests hold it bit for bit), what
  ``simulate`` uses with ``method: barrier``.
"""

from __future__ import annotations

import importlib.util
import os
from typing import Literal

KERNEL_ENV = "SHOWCTL_KERNEL"
"""Environment variable choosing the kernel: ``numpy`` or ``numba``."""

Kernel = Literal["numpy", "numba"]


def numba_available() -> bool:
    """True when numba can be imported."""
    return importlib.util.find_spec("numba") is not None


def kernel_name(override: str | None = None) -> Kernel:
    """The kernel to use: ``override``, else ``$SHOWCTL_KERNEL``, else numba when available.

    Raises
    ------
    showctl.errors.UsageError
        For a name other than ``numpy``/``numba``, or ``numba`` when it is not installed (a
        ``ValueError``).
    """
    from showctl.errors import UsageError

    name = override if override is not None else os.environ.get(KERNEL_ENV, "")
    name = name.strip().lower()
    if name == "":
        return "numba" if numba_available() else "numpy"
    if name == "numpy":
        return "numpy"
    if name == "numba":
        if not numba_available():
            raise UsageError(f"{KERNEL_ENV}=numba: numba is not installed (pip install numba)")
        return "numba"
    raise UsageError(f"{KERNEL_ENV}: expected numpy or numba, got {name!r}")


def use_numba(override: str | None = None) -> bool:
    """True when the compiled kernels are to be used."""
    return kernel_name(override) == "numba"
