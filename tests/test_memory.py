"""retain_freed_memory: a training step's freed activations are reused, not page-faulted in again."""

import subprocess
import sys

import pytest

from uniact_adapt.training.memory import uses_glibc

# Page faults per step of a small conv net's forward and backward, in a fresh process, once warm.
STEP_FAULTS = """
import resource, sys, torch
from uniact_adapt.training.memory import retain_freed_memory
if sys.argv[1] == "retain":
    assert retain_freed_memory()
torch.set_num_threads(1)
net = torch.nn.Sequential(torch.nn.Conv2d(3, 32, 3, padding=1), torch.nn.GroupNorm(8, 32), torch.nn.GELU(), torch.nn.Conv2d(32, 32, 3, padding=1))
x = torch.rand(16, 3, 96, 96)
def step():
    net(x).square().mean().backward()
for _ in range(5):  # until the heap has grown to what a step needs
    step()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(5):
    step()
print((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before) / 5)
"""


def _faults_per_step(mode: str) -> float:
    done = subprocess.run([sys.executable, "-c", STEP_FAULTS, mode], capture_output=True, text=True, check=True)
    return float(done.stdout.split()[-1])


@pytest.mark.skipif(not uses_glibc(), reason="the C library is not glibc")
def test_freed_activations_are_reused_instead_of_faulted_in_again():
    default, retained = _faults_per_step("default"), _faults_per_step("retain")
    assert default > 5_000, "the control should page-fault its activations in every step"
    assert retained < default / 3
