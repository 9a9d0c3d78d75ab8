"""Writing result files: atomically (never a half-written output) and as strict JSON."""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

import numpy as np

from showctl.errors import UsageError


def jsonable(x: Any) -> Any:
    """``x`` with numpy scalars/arrays made plain, non-finite floats as ``None``, complex as
    ``[re, im]``: what ``json.dump(..., allow_nan=False)`` accepts."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, np.generic):
        return jsonable(x.item())
    if isinstance(x, bool) or x is None or isinstance(x, (int, str)):
        return x
    if isinstance(x, float):
        return x if math.isfinite(x) else None
    if isinstance(x, complex):
        return [jsonable(x.real), jsonable(x.imag)]
    return x


@contextmanager
def atomic_output(path: str | os.PathLike[str], mode: str = "w") -> Iterator[IO[Any]]:
    """Open a temporary file beside ``path``; rename it onto ``path`` only on success.

    Raises
    ------
    UsageError
        When the folder of ``path`` does not exist.
    """
    target = Path(path)
    folder = target.resolve().parent
    if not folder.is_dir():
        raise UsageError(f"{target}: folder {target.parent} does not exist")
    fd, tmp = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=folder)
    try:
        with os.fdopen(fd, mode) as fh:
            yield fh
        os.replace(tmp, target)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def write_json(path: str | os.PathLike[str], data: Any) -> None:
    """Write ``data`` as indented strict JSON to ``path``, atomically."""
    with atomic_output(path) as fh:
        json.dump(jsonable(data), fh, indent=2, allow_nan=False)
        fh.write("\n")
