"""`showctl import` and `showctl export`: Skybrush shows (``.skyc``, Skybrush CSV) in and out."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated

import typer

from showctl.cli._app import app, finite, guarded, output_file
from showctl.errors import UsageError
from showctl.outputs import check_output_dir, check_output_file

MAX_EXPORT_FPS = 1000.0
"""Largest ``export --fps`` (Skybrush CSV rows per second)."""


def run_import(*, source: Path, out: Path, tol_m: float = 0.005) -> str:
    """Import ``source`` (a ``.skyc`` file, or a directory / ZIP of Skybrush CSV files) into the
    show file ``out``; return the summary line."""
    from showctl.skybrush import InterchangeError, dump_show_yaml, import_show

    if not (math.isfinite(tol_m) and tol_m > 0):
        raise InterchangeError(f"--tolerance-m: expected a positive distance, got {tol_m:g}")
    if source.exists() and not (source.is_file() or source.is_dir()):  # a FIFO would hang
        raise UsageError(f"{source}: not a regular file or directory (a FIFO, device or socket): "
                         "expected a .skyc file, a ZIP or a directory of Skybrush CSV files")
    try:
        check_output_file(out)
    except UsageError as exc:
        raise UsageError(f"--out {exc}") from None
    im = import_show(source, tol_m=tol_m)
    header = (f"Imported from the Skybrush show {source.name} by showctl import.\n"
              f"Positions within {im.max_error_m * 1000:.2f} mm of the Skybrush trajectories at "
              f"{im.samples} sample times; colours as keys"
              + (f", {im.blinks} of them blinking." if im.blinks else "."))
    dump_show_yaml(im.data, out, header)
    blinks = f" ({im.blinks} blinking)" if im.blinks else ""
    return (f"{out}: {im.show.n} drones, {im.keyframes} keyframes, {im.light_keys} light keys"
            f"{blinks}, "
            f"{im.show.duration_s:g} s; largest position deviation {im.max_error_m * 1000:.2f} mm "
            f"at {im.samples} samples")


def run_export(*, show_path: Path, fmt: str, out: Path, fps: float = 4.0) -> str:
    """Export the show file ``show_path`` as Skybrush ``skyc`` or ``csv`` to ``out``; return the
    summary line."""
    from showctl.show import load_show
    from showctl.skybrush import CsvExport, InterchangeError, export_show

    if fmt not in ("skyc", "csv"):
        raise InterchangeError(f"--format: expected skyc or csv, got {fmt!r}")
    if not (math.isfinite(fps) and 0 < fps <= MAX_EXPORT_FPS):
        raise InterchangeError(f"--fps {fps:g}: expected a rate > 0 and <= {MAX_EXPORT_FPS:g}")
    try:
        if fmt == "csv" and out.suffix.lower() != ".zip":
            check_output_dir(out)
        else:
            check_output_file(out)
    except UsageError as exc:
        raise UsageError(f"--out {exc}") from None
    show = load_show(show_path)
    res = export_show(show, fmt, out, fps=fps)
    if isinstance(res, CsvExport):
        return f"{out}: Skybrush CSV, {res.drones} drones, {res.rows} rows each ({fps:g} per s)"
    lights = (f"colours read back equal at {res.light_checks} instants" if not res.light_mismatches
              else f"colours read back differ at {res.light_mismatches} (instant, drone) pairs "
                   f"of {res.light_checks} instants")
    return (f"{out}: Skybrush .skyc, {res.drones} drones, {res.segments} Bezier segments each, "
            f"fit within {res.max_fit_error_m * 1000:.2f} mm of the planned positions; {lights}")


@app.command("import")
@guarded
def import_cmd(
    source: Annotated[Path, typer.Argument(help="A Skybrush .skyc file, or a directory (or ZIP) "
                                                "of Skybrush CSV files, one per drone.")],
    out: Annotated[Path, typer.Option("--out", callback=output_file(),
                                      help="The show file (YAML) to write.")],
    tolerance_m: Annotated[float, typer.Option(
        "--tolerance-m", help="Largest deviation from the Skybrush positions, m.")] = 0.005,
) -> None:
    """Bring a Skybrush show (Skybrush Studio for Blender's .skyc or CSV) into a show file v1."""
    typer.echo(run_import(source=source, out=out, tol_m=tolerance_m))


@app.command("export")
@guarded
def export_cmd(
    show: Annotated[Path, typer.Argument(help="The show file (YAML).")],
    fmt: Annotated[str, typer.Option("--format", help="skyc or csv.")],
    out: Annotated[Path, typer.Option("--out", help="The .skyc file, or the CSV directory "
                                                    "(or a .zip).")],
    fps: Annotated[float, typer.Option(callback=finite(gt=0, le=MAX_EXPORT_FPS),
                                       help="CSV rows per second.")] = 4.0,
) -> None:
    """Write a show's flown positions (h(t) lifted by altitude_m) and colours for Skybrush."""
    typer.echo(run_export(show_path=show, fmt=fmt, out=out, fps=fps))
