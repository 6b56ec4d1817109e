"""``python -m sklearn_piesn``: the command line (see :mod:`sklearn_piesn._cli`)."""

import sys

from ._cli import main

__all__ = ["main"]

if __name__ == "__main__":
    sys.exit(main())
