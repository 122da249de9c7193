"""OpenCV's out-of-memory error (a ``cv2.error``, not a ``MemoryError``) is recognised as out of
memory, so the command-line tools print their one line for it too."""

from __future__ import annotations

import subprocess
import sys

from tests.conftest import REPO

CODE = """
import resource
import cv2, numpy as np
from nets.cliargs import is_out_of_memory
soft, hard = resource.getrlimit(resource.RLIMIT_AS)
used = int(open('/proc/self/statm').read().split()[0]) * resource.getpagesize()
resource.setrlimit(resource.RLIMIT_AS, (used + (256 << 20), hard))
try:
    cv2.resize(np.zeros((2, 2), np.uint8), (40000, 40000))
except Exception as exc:
    print(type(exc).__name__, is_out_of_memory(exc))
try:
    cv2.resize(np.zeros((2, 2), np.uint8), (0, 0))
except Exception as exc:
    print(type(exc).__name__, is_out_of_memory(exc))
print('MemoryError', is_out_of_memory(MemoryError()))
"""


def test_opencv_out_of_memory_is_out_of_memory():
    out = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, cwd=REPO)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.split("\n")
    assert lines[0] == "error True"  # cv2.error with OpenCV's no-memory code
    assert lines[1] == "error False"  # another cv2.error is not
    assert lines[2] == "MemoryError True"
