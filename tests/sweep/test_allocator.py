"""A sweep worker keeps its large arrays on the heap (``worker.tune_allocator``), even when it was
started the way Dask's nannies start workers (``MALLOC_TRIM_THRESHOLD_=65536``, which fixes
glibc's mmap threshold at 128 KiB). Checked by glibc's own accounting (``mallinfo2``: bytes in
mmapped chunks) in a fresh process started with that setting."""
import ctypes.util
import json
import os
import platform
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]

PROBE = r"""
import ctypes, json
import numpy as np

class MallInfo2(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd",
                                                 "usmblks", "fsmblks", "uordblks", "fordblks",
                                                 "keepcost")]

libc = ctypes.CDLL(None)
libc.mallinfo2.restype = MallInfo2

def mmapped_while_holding(n_bytes):
    a = np.ones(n_bytes // 8)
    held = libc.mallinfo2().hblkhd
    del a
    return held

from brace_design.sweep.worker import limit_threads
before = mmapped_while_holding(8 << 20)
limit_threads()                      # what every worker runs before its first case
after = mmapped_while_holding(8 << 20)
print(json.dumps({"before": before, "after": after}))
"""


@pytest.mark.skipif(platform.system() != "Linux" or not ctypes.util.find_library("c"),
                    reason="glibc's mallopt / mallinfo2")
def test_worker_arrays_leave_the_mmap_path_under_dask_s_trim_setting():
    env = {**os.environ, "MALLOC_TRIM_THRESHOLD_": "65536",
           "PYTHONPATH": os.pathsep.join([str(ROOT), *filter(None, [os.environ.get("PYTHONPATH")])])}
    try:
        ctypes.CDLL(None).mallinfo2
    except AttributeError:
        pytest.skip("glibc older than 2.33 (no mallinfo2)")
    out = subprocess.run([sys.executable, "-c", PROBE], env=env, capture_output=True, text=True,
                         timeout=120)
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout.strip().splitlines()[-1])
    # with the nanny's setting an 8 MiB array is its own mmap; after the worker's set-up it is not
    assert got["before"] >= 8 << 20, got
    assert got["after"] < 8 << 20, got
