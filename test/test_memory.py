"""totp_ros.memory: after keep_freed_memory a retime's arrays come from the heap (glibc), where
before they were each mapped anew; checked in fresh processes, by where a 1 MB array lies
against the heap's end (sbrk(0)). And a retime in such a process gives the same trajectory."""
import json
import platform
import subprocess
import sys
from pathlib import Path

import pytest

CONFIG = Path(__file__).resolve().parents[1] / "config" / "panda.yaml"

PROBE = """
import ctypes, ctypes.util, json, sys
import numpy as np
from totp_ros.memory import keep_freed_memory
took = keep_freed_memory() if sys.argv[1] == "keep" else None
libc = ctypes.CDLL(ctypes.util.find_library("c"))
libc.sbrk.restype, libc.sbrk.argtypes = ctypes.c_void_p, [ctypes.c_long]
block = np.empty(2 ** 20 // 8)
print(json.dumps({"took": took, "in_heap": block.ctypes.data < libc.sbrk(0)}))
"""


def probe(mode: str) -> dict:
    out = subprocess.run([sys.executable, "-c", PROBE, mode], capture_output=True, text=True,
                         check=True)
    return json.loads(out.stdout)


@pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="mallopt is glibc's")
def test_freed_memory_is_kept_in_the_heap():
    assert probe("default")["in_heap"] is False  # glibc maps a 1 MB block on its own
    kept = probe("keep")
    assert kept["took"] is True and kept["in_heap"] is True


def test_a_retime_is_the_same_with_it():
    """The allocator's settings change where arrays lie, never what is computed."""
    script = """
import json, sys
import numpy as np
from totp_ros.config import load_retimer
from totp_ros.memory import keep_freed_memory
if sys.argv[1] == "keep":
    keep_freed_memory()
retimer = load_retimer(sys.argv[2])
rng = np.random.default_rng(4)
middle = (retimer.limits.position_lower + retimer.limits.position_upper) / 2
poses = middle + (rng.random((5, retimer.limits.dof)) - 0.5)
result = retimer.retime(poses, efforts=False)
print(json.dumps([result.duration, result.trajectory.q.tolist()]))
"""
    runs = [json.loads(subprocess.run([sys.executable, "-c", script, mode, str(CONFIG)],
                                      capture_output=True, text=True, check=True).stdout)
            for mode in ("keep", "no")]
    assert runs[0] == runs[1]
