"""foamlab.sim.allocator: a step's freed work arrays are reused without faulting their pages in."""

import os
import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(
    not sys.platform.startswith("linux") or "glibc" not in (os.confstr("CS_GNU_LIBC_VERSION") or ""),
    reason="the thresholds are glibc's")

# Minor page faults a step of the 10,000-bubble benchmark foam at draft (its arrays are over
# glibc's default 128 KiB mmap threshold), in a second 0.4 s window; printed with whether the thresholds
# were applied.
STEPS = """
import resource, foamlab
from foamlab.bench.sim import foam_scene
from foamlab.sim import allocator
sim = foamlab.Simulator(foam_scene(10_000, "draft"))
for window in range(2):  # the first compiles what a cold cache lacks (rebuilds, checks)
    f0, s0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt, sim.stats["steps"]
    sim.advance(0.4)
steps = sim.stats["steps"] - s0
print(allocator.keep_freed_memory(), (resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0) / steps)
"""


def _faults_a_step(setting):
    env = dict(os.environ)
    env.pop("FOAMLAB_MALLOC", None)
    env.pop("GLIBC_TUNABLES", None)
    if setting is not None:
        env["FOAMLAB_MALLOC"] = setting
        # glibc's starting thresholds (128 KiB each), pinned: left free, glibc raises them as
        # blocks are freed, by how much depending on the order of frees, and the baseline's faults
        # a step varied from run to run (5.9 once in CI where it is usually hundreds)
        env["GLIBC_TUNABLES"] = "glibc.malloc.mmap_threshold=131072:glibc.malloc.trim_threshold=131072"
    out = subprocess.run([sys.executable, "-c", STEPS], env=env, capture_output=True, text=True,
                         check=True, timeout=300).stdout.split()
    return out[0] == "True", float(out[1])


def test_steps_reuse_freed_memory_without_page_faults():
    applied, faults = _faults_a_step(None)
    default_applied, default_faults = _faults_a_step("default")
    assert applied and not default_applied
    # glibc's defaults: hundreds a step (each about 2 us on a VM); kept: a handful at most
    assert default_faults > 50, f"the default allocator faulted only {default_faults} a step"
    assert faults < 0.1 * default_faults, f"{faults} faults a step against {default_faults}"
