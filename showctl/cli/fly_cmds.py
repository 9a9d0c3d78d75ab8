"""Commands of showctl's CLI (registered on the shared app)."""

from __future__ import annotations

from showctl.cli._app import app, guarded  # noqa: F401
