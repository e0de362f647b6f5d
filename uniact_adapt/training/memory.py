"""Keep freed tensor memory in the process for the next training step.

glibc gives large freed blocks back to the kernel (blocks over its mmap threshold, and free space
at the top of the heap over its trim threshold), so every step's activations are page-faulted
in and zeroed again: a trained-backbone step of batch 32 took 15,000-22,000 page faults and
157-163 ms on 2 cores, 125-133 ms without them (research/probes/backbone_step_faults.py).
`retain_freed_memory` raises both thresholds, so the blocks stay mapped and are reused; what is
computed does not change, only where its memory comes from.
"""

from __future__ import annotations

import ctypes
import platform

# mallopt's parameter numbers (glibc's malloc.h).
M_TRIM_THRESHOLD = -1
M_MMAP_THRESHOLD = -3
# glibc caps the mmap threshold at 32 MiB on 64-bit; blocks over it are still mapped afresh.
MMAP_THRESHOLD_MAX = 32 * 1024 * 1024
# Free memory kept at the top of the heap before it is returned: above a step's working set.
TRIM_THRESHOLD = 1024 * 1024 * 1024


def uses_glibc() -> bool:
    return platform.system() == "Linux" and platform.libc_ver()[0] == "glibc"


def retain_freed_memory() -> bool:
    """Raise glibc's malloc thresholds for this process; False where the C library is not glibc
    (nothing changes there)."""
    if not uses_glibc():
        return False
    mallopt = ctypes.CDLL(None).mallopt  # the process's own C library
    return bool(mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_MAX)) and bool(mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD))
