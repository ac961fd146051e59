#!/usr/bin/env python3
"""The Python benchmarks of issue 6, from a clone: `safereflex bench --python` with this clone's
Panda URDF (tests/data/robots/panda.urdf).

    python benches/bench_python.py [--samples N] [--repeats R] [--core N] [--json PATH] ...

Every option of `safereflex bench` is passed on (safereflex bench --help). It needs safereflex
installed (pip install . or scripts/quickstart.sh) and, for the NumPy + Pinocchio peer, the
wheel `pin`. What it measures and prints: benches/README.md, section "From Python".
"""

import sys
from pathlib import Path

PANDA = Path(__file__).resolve().parents[1] / "tests" / "data" / "robots" / "panda.urdf"


def main(argv):
    try:
        from safereflex import cli
    except ImportError as e:
        print(f"bench_python.py: cannot import safereflex ({e}): install it first (pip install . from the clone)",
              file=sys.stderr)
        return 1
    if "--panda" not in argv and PANDA.is_file():
        argv = [*argv, "--panda", str(PANDA)]
    return cli.main(["bench", "--python", *argv])


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
