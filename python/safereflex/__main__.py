"""`python -m safereflex ...` is the `safereflex` command."""

import sys

from .cli import main

sys.exit(main())
