"""The ``run-tree`` command line."""

from __future__ import annotations

import sys


def main(argv: list[str] | None = None) -> int:
    print("run-tree: the executive is not built yet (see issue 5)", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
