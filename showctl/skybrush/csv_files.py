"""Skybrush CSV: one file per drone, rows ``time, x, y, z, red, green, blue``.

As Skybrush Studio for Blender writes and reads them: a header (``Time_msec,X,Y,Z,R,G,B``, or
``Time [msec],x [m],y [m],z [m],Red,Green,Blue``), times in integer milliseconds, positions in
metres in Skybrush's show frame (see :mod:`showctl.skybrush.frames`), colours 0..255; the file's
stem names the drone; files are usually exchanged as a ZIP. Positions are samples (Skybrush
Studio joins them with straight lines); each colour holds until the next sample.
"""

from __future__ import annotations

import os
import re
import shutil
import tempfile
import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from showctl.outputs import atomic_output, current_umask
from showctl.show import Show
from showctl.skybrush.errors import InterchangeError
from showctl.skybrush.frames import skybrush_to_show
from showctl.skybrush.lights import LightPieces, pieces_from_lights, pieces_from_samples
from showctl.skybrush.model import SkybrushShow
from showctl.skybrush.skyc import drone_names, flown_sampler, structural_times

HEADER = "Time_msec,X,Y,Z,R,G,B"
"""The header line written: the one of Skybrush's CSV exporter add-on, and the only header
Skybrush Studio's "import zipped CSV" operator skips (it skips a first row starting with
``Time_msec`` and reads every other row as numbers, so the ``Time [msec],x [m],...`` header of
Studio's newer exporter is refused there); both are read here."""


def _natural(name: str) -> list[object]:
    return [int(s) if s.isdigit() else s.lower() for s in re.split(r"(\d+)", name)]


def _parse(text: str, where: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(t_s (T,), pos (T, 3) Skybrush frame, rgb (T, 3))`` of one CSV file's text."""
    times: list[float] = []
    pos: list[list[float]] = []
    rgb: list[list[float]] = []
    scale = 1e-3
    for ln, line in enumerate(text.splitlines(), start=1):
        cells = [c.strip() for c in line.split(",")]
        if not line.strip():
            continue
        if not times and ln == 1 and cells and not _is_number(cells[0]):
            head = cells[0].lower()
            if "msec" not in head and "ms" not in head and ("[s]" in head or head.endswith("_s")):
                scale = 1.0
            continue
        if len(cells) not in (4, 7):
            raise InterchangeError(
                f"{where}:{ln}: expected 7 columns (time ms, x, y, z, red, green, blue) or 4, "
                f"got {len(cells)}"
            )
        try:
            vals = [float(c) for c in cells]
        except ValueError:
            bad = next(c for c in cells if not _is_number(c))
            raise InterchangeError(f"{where}:{ln}: expected numbers, got {bad[:30]!r}") from None
        if not all(np.isfinite(vals)):
            raise InterchangeError(f"{where}:{ln}: expected finite numbers")
        t = vals[0] / 1000.0 if scale != 1.0 else vals[0]  # ms / 1000: the double nearest
        if times and t <= times[-1]:
            raise InterchangeError(
                f"{where}:{ln}: expected times strictly increasing, got {cells[0]} after a later "
                "or equal time"
            )
        c = vals[4:7] if len(vals) == 7 else [255.0, 255.0, 255.0]
        if any(v != int(v) or not 0 <= v <= 255 for v in c):
            raise InterchangeError(f"{where}:{ln}: expected colours as integers 0..255, got "
                                   f"{','.join(cells[4:7])}")
        times.append(t)
        pos.append(vals[1:4])
        rgb.append(c)
    if not times:
        raise InterchangeError(f"{where}: expected at least one row of samples, got none")
    return np.asarray(times), np.asarray(pos), np.asarray(rgb)


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _members(path: Path) -> list[tuple[str, str, str]]:
    """``(name, where, text)`` of every CSV file in a directory or a ZIP, naturally sorted."""
    out = []
    if path.is_dir():
        files = sorted((p for p in path.iterdir() if p.suffix.lower() == ".csv"),
                       key=lambda p: _natural(p.name))
        for p in files:
            try:
                out.append((p.stem, str(p), p.read_text(encoding="utf-8")))
            except (OSError, UnicodeDecodeError) as exc:
                raise InterchangeError(f"{p}: unreadable ({exc})") from None
    else:
        try:
            with zipfile.ZipFile(path) as z:
                names = sorted((n for n in z.namelist() if n.lower().endswith(".csv")),
                               key=_natural)
                for n in names:
                    out.append((Path(n).stem, f"{path}: {n}", z.read(n).decode("utf-8")))
        except (zipfile.BadZipFile, OSError, UnicodeDecodeError) as exc:
            raise InterchangeError(f"{path}: expected a directory or a ZIP of Skybrush CSV "
                                   f"files, got {exc}") from None
    if not out:
        raise InterchangeError(f"{path}: expected Skybrush CSV files (*.csv), found none")
    return out


def read_csv(path: str | os.PathLike[str]) -> SkybrushShow:
    """Read a directory (or a ZIP) of Skybrush CSV files, one per drone, into showctl's frame.

    The samples of all drones are put on the union of their times (a drone's position between
    its own samples is interpolated linearly, as Skybrush Studio does).

    Raises
    ------
    InterchangeError
        ``FILE:LINE: expected ...`` for a bad row.
    """
    p = Path(path)
    files = _members(p)
    parsed = [(_parse(text, where), nm) for nm, where, text in files]
    t = np.unique(np.concatenate([x[0][0] for x in parsed]))
    pos = np.stack([
        np.stack([np.interp(t, ts, ps[:, k]) for k in range(3)], axis=-1)
        for (ts, ps, _), _ in parsed
    ], axis=1)
    lights: list[LightPieces] = [pieces_from_samples(ts, rgb) for (ts, _, rgb), _ in parsed]
    static = np.all(np.abs(np.diff(pos, axis=0)) <= 1e-9, axis=(1, 2))
    enu = skybrush_to_show(pos)
    home = enu[0].copy()
    home[:, 2] = 0.0  # Skybrush CSV has no home: on the ground below the first sample
    return SkybrushShow(
        source=str(p), title=p.stem, names=tuple(nm for _, nm in parsed), home_enu_m=home,
        t_s=t, pos_enu_m=enu, static=static, lights=tuple(lights),
        duration_s=float(max(t[-1], 1e-3)),
    )


def colour_edges_ms(show: Show) -> np.ndarray:
    """Every instant some drone's colour jumps (a step key, a blink edge) on ``[0, duration]``,
    as the first whole millisecond at or after it (from it on the row has the new colour)."""
    if show.lights is None:
        return np.zeros(0)
    dur = float(show.duration_s)
    bounds = []
    for p in pieces_from_lights(show.lights, show.n, dur):
        left, right = p.limits(p.start_s)
        jump = np.any(np.abs(left - right) > 1e-9, axis=1)
        bounds.append(p.start_s[jump])
    t = np.unique(np.concatenate(bounds)) if bounds else np.zeros(0)
    ms = np.ceil(np.round(t * 1000.0, 6))
    return np.unique(ms[(ms >= 0) & (ms <= round(dur * 1000.0))])


@dataclass(frozen=True)
class CsvExport:
    """What :func:`write_csv` wrote: the directory (or ZIP), drones, rows per drone."""

    path: str
    drones: int
    rows: int


def write_csv(path: str | os.PathLike[str], show: Show, *, fps: float = 4.0) -> CsvExport:
    """Write ``show``'s flown positions and colours as Skybrush CSV, sampled at ``fps``, at
    every colour edge (:func:`colour_edges_ms`: a row there keeps a blink's or a step's edge,
    which a reader holds each row's colour from) and at every instant the reference changes form
    (:func:`~showctl.skybrush.skyc.structural_times`, to the ms: keyframe arrivals, hold ends,
    motion starts and ends, where the import looks for the keyframes).

    ``path`` ending in ``.zip``: one ZIP of the files (as Skybrush Studio exchanges them);
    otherwise a new (or empty) directory, created atomically. Times are integer ms, positions
    Skybrush's frame to 0.1 mm (the flown positions at each row's instant), colours the show's
    colours at each row.
    """
    target = Path(path)
    dur = float(show.duration_s)
    step_ms = 1000.0 / fps
    t_ms = np.unique(np.concatenate([np.round(np.arange(0.0, dur * 1000.0 + 1e-6, step_ms)),
                                     [round(dur * 1000.0)], colour_edges_ms(show),
                                     np.round(structural_times(show) * 1000.0)]))
    t = t_ms / 1000.0
    pos, _ = flown_sampler(show)(t)
    rgb = np.zeros((len(t), show.n, 3), dtype=int)
    if show.lights is None:
        rgb[:] = 255
    else:
        for k, tk in enumerate(t):
            rgb[k] = show.lights.rgb(float(tk))
    texts = []
    for i in range(show.n):
        rows = [HEADER] + [
            f"{int(tm)},{pos[k, i, 0]:.4f},{pos[k, i, 1]:.4f},{pos[k, i, 2]:.4f},"
            f"{rgb[k, i, 0]},{rgb[k, i, 1]},{rgb[k, i, 2]}"
            for k, tm in enumerate(t_ms)
        ]
        texts.append("\n".join(rows) + "\n")
    names = drone_names(show.n)
    if target.suffix.lower() == ".zip":
        with atomic_output(target, "wb") as fh, zipfile.ZipFile(fh, "w", zipfile.ZIP_DEFLATED) as z:
            for nm, text in zip(names, texts, strict=True):
                z.writestr(f"{nm}.csv", text)
        return CsvExport(str(target), show.n, len(t))
    if target.exists() and (not target.is_dir() or any(target.iterdir())):
        raise InterchangeError(f"{target}: expected a new or empty directory for the CSV files")
    parent = target.resolve().parent
    if not parent.is_dir():
        raise InterchangeError(f"{target}: folder {target.parent} does not exist")
    tmp = Path(tempfile.mkdtemp(prefix=f".{target.name}.", dir=parent))
    os.chmod(tmp, 0o777 & ~current_umask())  # mkdtemp makes it 0700; a folder gets the umask
    try:
        for nm, text in zip(names, texts, strict=True):
            (tmp / f"{nm}.csv").write_text(text, encoding="utf-8")
        if target.exists():
            target.rmdir()
        os.replace(tmp, target)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return CsvExport(str(target), show.n, len(t))
