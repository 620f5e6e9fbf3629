"""Hand freed heap memory back to the OS.

Interleaving DART's many small per-step allocations with torch's large batch tensors makes glibc's
heap grow without bound; glibc returns it on `malloc_trim`. Calling this once per episode keeps the
resident size flat.
"""

from __future__ import annotations

import ctypes
import ctypes.util

_libc_name = ctypes.util.find_library("c")
_malloc_trim = getattr(ctypes.CDLL(_libc_name), "malloc_trim", None) if _libc_name else None


def release_free_memory() -> None:
    if _malloc_trim is not None:
        _malloc_trim(0)
