"""showctl: ground-control choreographer for drone light shows.

Architecture (see README): ``show`` -> ``control`` -> ``sim``/``preflight`` -> ``fly`` -> ``cli``.
Only ``showctl.link`` and the top-level ``sitl`` package import pymavlink.
"""

from __future__ import annotations

__version__ = "0.1.0"
