"""Loopback addresses of this test session, so that two suites on one machine never bind the same one.

Every test that starts a controller simulator or a camera server binds its own address, and the
controller's ports are fixed (30001-30004, 29999, as on a real UR controller), so the address is what
keeps two servers apart. ``loopback(N)`` is ``127.A.B.N``, where ``A.B`` is drawn from the session's
test-run id (shared by all xdist workers of one ``pytest`` run; a fresh one per run without xdist):
a second suite running beside this one gets other addresses. The last byte ``N`` stays each module's
own (listed in its docstring), so that modules on different workers never share one either.
"""

from __future__ import annotations

import hashlib
import os
import uuid


def _session_prefix() -> str:
    run = os.environ.get("PYTEST_XDIST_TESTRUNUID") or os.environ.setdefault("RIG_TEST_RUN_ID", uuid.uuid4().hex)
    drawn = int.from_bytes(hashlib.sha256(run.encode()).digest()[:4], "big")
    # 127.1.0.0 - 127.254.255.255: never 127.0.0.x, where a user's own controller simulator listens.
    return f"127.{1 + drawn % 254}.{(drawn // 254) % 256}"


PREFIX = _session_prefix()


def loopback(n: int) -> str:
    """The session's loopback address ending in ``n`` (1-254)."""
    if not 1 <= n <= 254:
        raise ValueError(f"loopback: expected a last byte in 1..254, got {n}")
    return f"{PREFIX}.{n}"
