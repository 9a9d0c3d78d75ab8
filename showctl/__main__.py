"""``python -m showctl``: the same as the ``showctl`` console script."""

from showctl.cli import main

main()
