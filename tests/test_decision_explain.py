"""The explanation fields of a Decision: the dominant ζ terms and the changed components."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from tipguard.observation import Command
from tipguard.physics.loads import TERM_NAMES
from tipguard.supervision.decision import CHANGE_TOL, command_changes, dominant_terms

finite = st.floats(-1e5, 1e5, allow_nan=False)


@given(st.lists(finite, min_size=11, max_size=11, unique=True))
def test_dominant_terms_are_the_three_lowest_in_ascending_order(values):
    row = np.array(values)
    got = dominant_terms(row, TERM_NAMES)
    expected = sorted(zip(values, TERM_NAMES, strict=True))[:3]
    assert [v for _, v in got] == [v for v, _ in expected]
    assert [n for n, _ in got] == [n for _, n in expected]


def test_a_row_with_a_nan_has_no_dominant_terms():
    row = np.arange(11.0)
    row[4] = np.nan
    assert dominant_terms(row, TERM_NAMES) == ()


@given(st.lists(finite, min_size=7, max_size=7), st.lists(finite, min_size=7, max_size=7))
def test_changes_are_the_components_beyond_the_tolerance(a, b):
    names = ("v_x", "v_y", "psi_dot", "j1", "j2", "j3", "j4")
    cmd = Command(np.array(a[:3]), np.array(a[3:]))
    nominal = Command(np.array(b[:3]), np.array(b[3:]))
    got = command_changes(cmd, nominal, names)
    for k, name in enumerate(names):
        d = a[k] - b[k]
        assert (name in got) == (abs(d) > CHANGE_TOL)
        if name in got:
            assert got[name] == d
    assert command_changes(cmd, None, names) == {}
