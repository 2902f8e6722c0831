"""What the compiled kernels' on-disk cache is keyed by.

numba's cache (``cache=True``) checks only the source file of the function it compiles, not the
modules whose jitted functions it compiles in (the point solver, the loss model, the fuel map).
A kernel built as a closure over :func:`source_hash` of those modules gets a cache key that
changes with them (numba keys a closure by its cell contents), so an edit there recompiles it
instead of loading stale machine code.
"""

from __future__ import annotations

import hashlib
from pathlib import Path


def source_hash(*modules) -> str:
    """SHA-256 of the source files of ``modules`` (in the order given)."""
    return hashlib.sha256(b"".join(Path(m.__file__).read_bytes() for m in modules)).hexdigest()
