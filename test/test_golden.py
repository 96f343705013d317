"""The golden traces of the offline paths (test/support/golden.py), reproduced bit for bit:
``stewart_ros.simulate`` on the paper's motions, the simulation core with every plant model on, the end
stops, and the model's public functions. The oracle is the recorded behaviour of an earlier commit
(named in each trace), not this code: a refactor that changes any bit of any number fails here."""

from __future__ import annotations

import numpy as np
import pytest

from support import golden


@pytest.mark.parametrize("name", sorted(golden.OFFLINE))
def test_reproduces_the_golden_trace(name):
    golden.assert_matches(name, golden.OFFLINE[name]())


def test_a_difference_of_one_ulp_is_seen():
    """The comparison is bit for bit: one unit in the last place of one number is a difference."""
    expected, _ = golden.load("simulate_section4")
    changed = dict(expected, position=expected["position"].copy())
    changed["position"][500, 2] = np.nextafter(changed["position"][500, 2], np.inf)
    assert golden.differences(expected, changed) == ["position: 1 of 3003 elements differ, by up to 5.551e-17"]
    assert golden.differences(expected, expected) == []


def test_on_another_kind_of_machine_a_change_of_physics_still_fails():
    """Recorded elsewhere, a trace is held to OTHER_MACHINE_RTOL: last bits pass, a micrometre does not."""
    expected, _ = golden.load("simulate_section4")
    elsewhere = {"machine": "another CPU; numpy 0; numba 0"}
    last_bits = dict(expected, position=expected["position"] * (1 + 1e-13))
    micrometre = dict(expected, position=expected["position"] + 1e-6)
    assert golden.unexplained_differences("t", expected, last_bits, elsewhere) == []
    assert golden.unexplained_differences("t", expected, micrometre, elsewhere)[0].startswith("position: ")
    equal = golden.rows_equal(elsewhere)
    row = expected["position"][500]
    assert equal(row, row * (1 + 1e-13)) and not equal(row, row + 1e-6)
    assert not golden.rows_equal({"machine": golden.machine()})(row, row * (1 + 1e-13))  # here: bit for bit
