"""`python -m safereflex.config OUT.md` writes the configuration reference (docs/configuration.md)."""

import sys

from .docs import _main

sys.exit(_main(sys.argv[1:]))
