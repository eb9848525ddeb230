"""The process settings of pycpm.parallel."""

import platform
import subprocess
import sys
from pathlib import Path

import pytest

GLIBC = sys.platform.startswith("linux") and platform.libc_ver()[0] == "glibc"
_HUGE_PAGES = Path("/sys/kernel/mm/transparent_hugepage/enabled")
#: With transparent huge pages always on, a fresh 64 MB mapping takes some 32 faults, not 16,384.
HUGE_PAGES_ALWAYS = _HUGE_PAGES.exists() and "[always]" in _HUGE_PAGES.read_text()

#: Page faults a dam-break step (5624 particles) takes after ten steps, the heap kept
#: (``on``) or glibc's default in place (``off``: keep_freed_memory made a no-op): the median of
#: twenty steps, since a step that reaches a new high-water mark of the heap faults in its new pages.
FAULTS_PER_STEP = """
import resource, sys
import pycpm.physics.step as step
if sys.argv[1] == "off":
    step.keep_freed_memory = lambda: None
from pycpm.case import load_case
from pycpm.generation.builder import build_particles
case = load_case("dam-break", ["particle_spacing=0.0025"]).case
from pycpm.stepping import stepper_for
stepper = stepper_for(case, build_particles(case), "superlu")
for _ in range(10):
    stepper.step(stepper.stable_time_step())
counts = []
for _ in range(20):
    before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    stepper.step(stepper.stable_time_step())
    counts.append(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
print(sorted(counts)[len(counts) // 2])
"""


def faults(script: str, mode: str) -> float:
    """The last number ``script`` prints, run in a fresh interpreter with ``mode`` as its argument."""
    result = subprocess.run(
        [sys.executable, "-c", script, mode], capture_output=True, text=True, check=True, timeout=300
    )
    return float(result.stdout.split()[-1])


@pytest.mark.skipif(not GLIBC, reason="glibc's heap settings")
def test_a_step_reuses_the_memory_the_last_step_freed():
    # A kept heap faults only at a new high-water mark; glibc's default maps fresh pages every step.
    kept, default = faults(FAULTS_PER_STEP, "on"), faults(FAULTS_PER_STEP, "off")
    assert kept < 0.1 * default, (kept, default)


#: Page faults of filling a 64 MB array (16,384 pages of 4 kB) inside a Numba kernel after one as
#: large was freed. (NumPy itself asks for huge pages for its large arrays; Numba does not.)
LARGE_ARRAY_FAULTS = """
import resource, sys
import numba
import numpy as np
from pycpm.parallel import keep_freed_memory
if sys.argv[1] == "on":
    keep_freed_memory()
@numba.njit
def fill(n):
    return np.ones(n)[-1]
fill(2**23)
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
fill(2**23)
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""


@pytest.mark.skipif(not GLIBC or HUGE_PAGES_ALWAYS, reason="glibc's heap settings, pages of 4 kB")
def test_arrays_above_the_mmap_threshold_reuse_freed_memory_too():
    kept, default = faults(LARGE_ARRAY_FAULTS, "on"), faults(LARGE_ARRAY_FAULTS, "off")
    assert default > 10_000, default  # glibc maps it afresh: one fault a page
    assert kept < 0.05 * default, (kept, default)
