"""A learned baseline's networks start from its recipe's seed: the same initial weights in every
process, whatever torch's random state was when the method was made."""

from __future__ import annotations

import hashlib
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from cartbench.predictor import get_method

LEARNED = ("state-difference", "associated-points", "ancsh", "ditto")


def _weights_digest(method) -> str:
    """sha256 over every parameter and buffer of the method's torch modules, by attribute
    name; "" when the method builds no network before a fit."""
    h = hashlib.sha256()
    for name in sorted(vars(method)):
        module = getattr(method, name)
        if isinstance(module, torch.nn.Module):
            for key, t in sorted(module.state_dict().items()):
                h.update(f"{name}.{key}".encode())
                h.update(t.detach().cpu().numpy().tobytes())
    return h.hexdigest()


@pytest.mark.parametrize("name", LEARNED)
def test_initial_weights_do_not_depend_on_the_global_random_state(name):
    torch.manual_seed(1)
    first = _weights_digest(get_method(name)({"recipe": "tiny"}))
    torch.manual_seed(2)
    torch.rand(1000)
    before = torch.random.get_rng_state()
    second = get_method(name)({"recipe": "tiny"})
    assert _weights_digest(second) == first
    assert torch.equal(torch.random.get_rng_state(), before), "construction moved torch's RNG"


def test_initial_weights_are_the_same_in_two_processes():
    # torch starts each process from a random seed; the networks must not inherit it.
    code = ("import sys; sys.path.insert(0, {tests!r}); from test_learned_init import "
            "_weights_digest; from cartbench.predictor import get_method; "
            "print(_weights_digest(get_method('state-difference')({{'recipe': 'tiny'}})), "
            "_weights_digest(get_method('ditto')({{'recipe': 'tiny'}})))")
    tests = str(Path(__file__).parent)
    runs = [subprocess.run([sys.executable, "-c", code.format(tests=tests)], capture_output=True,
                           text=True, check=True).stdout.split()[-2:] for _ in range(2)]
    assert runs[0] == runs[1]
    assert all(len(d) == 64 for d in runs[0])
