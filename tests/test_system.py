"""DelaySystem: validated, immutable, channel order exposed."""

import control
import numpy as np
import pytest

import linpred


def test_order_is_a_stable_ascending_permutation():
    sys = linpred.DelaySystem(np.eye(2), np.ones((2, 4)), [0.5, 0.0, 0.5, 0.2])
    np.testing.assert_array_equal(sys.order, [1, 3, 0, 2])  # ties keep the user's order
    np.testing.assert_array_equal(sys.delays, [0.5, 0.0, 0.5, 0.2])  # user's order untouched
    assert (sys.n, sys.m) == (2, 4)


def test_is_immutable_and_copies_its_input():
    A = np.eye(2)
    sys = linpred.DelaySystem(A, np.ones((2, 1)), [0.1])
    A[0, 0] = 5.0
    assert sys.A[0, 0] == 1.0
    for array in (sys.A, sys.B, sys.delays, sys.order):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 0
    with pytest.raises(AttributeError):
        sys.A = np.zeros((2, 2))


def test_from_statespace_keeps_A_and_B():
    plant = control.ss([[0.0, 1.0], [-2.0, -3.0]], [[0.0, 1.0], [1.0, 0.0]], np.eye(2), np.zeros((2, 2)))
    sys = linpred.DelaySystem.from_statespace(plant, [0.3, 0.1])
    np.testing.assert_array_equal(sys.A, plant.A)
    np.testing.assert_array_equal(sys.B, plant.B)
    np.testing.assert_array_equal(sys.order, [1, 0])
    assert repr(sys) == "DelaySystem(n=2, m=2, delays=[0.3, 0.1])"


def test_scalar_delay_for_a_single_input_and_with_delays():
    sys = linpred.DelaySystem([[1.0]], [[1.0]], 0.4)
    np.testing.assert_array_equal(sys.delays, [0.4])
    np.testing.assert_array_equal(sys.with_delays([0.8]).delays, [0.8])


def test_from_statespace_keeps_the_output_matrix_and_refuses_a_feedthrough():
    plant = control.ss([[0.0, 1.0], [-2.0, -3.0]], [[0.0], [1.0]], [[1.0, 0.0]], [[0.0]], outputs=["angle"])
    sys = linpred.DelaySystem.from_statespace(plant, [0.3], output_delays=[0.05])
    np.testing.assert_array_equal(sys.C, [[1.0, 0.0]])
    assert sys.output_delays.tolist() == [0.05] and sys.output_labels == ("angle",) and sys.p == 1
    assert linpred.DelaySystem.from_statespace(plant, [0.3]).output_delays.tolist() == [0.0]
    with pytest.raises(ValueError, match=r"`sys` must be strictly proper \(D = 0\); found a feedthrough "
                                         r"D\[0, 0\] = 2.5"):
        linpred.DelaySystem.from_statespace(control.ss(plant.A, plant.B, plant.C, [[2.5]]), [0.3])


def test_validated_copies_are_float_and_independent_of_the_input_type():
    sys = linpred.DelaySystem(np.array([[0, 1], [0, 0]], dtype=np.int32), [[0], [1]], np.array(1))
    same = linpred.DelaySystem([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [1.0])
    for a, b in ((sys.A, same.A), (sys.B, same.B), (sys.delays, same.delays)):
        assert a.dtype == np.float64
        np.testing.assert_array_equal(a, b)


def test_print_shows_matrices_delays_and_names_as_python_control_does():
    sys = linpred.DelaySystem([[0.0, 1.0], [-2.0, -3.0]], [[0.0], [1.0]], [0.25], states=["p", "v"], inputs=["F"])
    text = str(sys)
    assert text.splitlines()[:4] == ["<DelaySystem>: X'(t) = A X(t) + sum_i b_i U_i(t - D_i)", "Inputs (1): ['F']",
                                     "States (2): ['p', 'v']", "Delays: F: 0.25"]
    assert "A = [[ 0.  1.]\n     [-2. -3.]]" in text and "B = [[0.]\n     [1.]]" in text
    assert repr(sys) == "DelaySystem(n=2, m=1, delays=[0.25])"


def test_plants_compare_by_value():
    a = linpred.DelaySystem([[1.0]], [[2.0]], [0.5], states=["x"])
    assert a == linpred.DelaySystem(np.array([[1]]), [[2]], 0.5, states=["x"]) and len({a, a.with_delays([0.5])}) == 1
    assert a != a.with_delays([0.6]) and a != linpred.DelaySystem([[1.0]], [[2.0]], [0.5]) and a != "a"
