"""The process's memory allocator, set for repeated retimes (glibc's malloc; no ROS here)."""
from __future__ import annotations

import ctypes
import ctypes.util

# glibc's mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3
# Blocks up to this size come from the heap, not each from its own mmap: glibc's largest
# (DEFAULT_MMAP_THRESHOLD_MAX on 64 bits). A retime's arrays are 0.1 to a few MB (700 grid
# points x 51 segment rows x 8 bytes: 0.3 MB) and are allocated and freed anew on every call.
MMAP_THRESHOLD = 32 * 2 ** 20
# Free memory at the top of the heap kept up to this, not given back to the system after each
# retime: given back, every retime faulted its arrays' pages in again. Measured interleaved on
# sparse Panda paths (4 to 8 poses, CPU time): 20 % to 30 % of a retime; twice the threshold
# above, as glibc's own dynamic setting keeps it.
TRIM_THRESHOLD = 2 * MMAP_THRESHOLD


def keep_freed_memory() -> bool:
    """Have malloc keep freed blocks up to MMAP_THRESHOLD in the heap and the heap's free top
    up to TRIM_THRESHOLD, for the whole process. Returns whether the C library took it (False
    where it is not glibc)."""
    try:
        mallopt = ctypes.CDLL(ctypes.util.find_library("c")).mallopt
    except (OSError, AttributeError, TypeError):
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD)) \
        and bool(mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD))
