"""linearize and jacobians against closed-form Jacobians; the stated error holds; bad points are named."""

import math

import numpy as np
import pytest

import linpred
import linpred.nonlinear as nl


def pendulum(t, x, u):
    """theta'' = (g / l) sin(theta) - c theta' + u cos(theta): Jacobians in closed form at any point."""
    return [x[1], 9.81 * math.sin(x[0]) - 0.3 * x[1] + u[0] * math.cos(x[0])]


def pendulum_numpy(t, x, u):  # the same with NumPy functions, which take complex arguments
    return [x[1], 9.81 * np.sin(x[0]) - 0.3 * x[1] + u[0] * np.cos(x[0])]


def exact(theta, u):
    A = np.array([[0.0, 1.0], [9.81 * math.cos(theta) - u * math.sin(theta), -0.3]])
    return A, np.array([[0.0], [math.cos(theta)]])


@pytest.mark.parametrize("f, method", [(pendulum, "central differences"), (pendulum_numpy, "complex step")])
@pytest.mark.parametrize("theta, rate, u", [(0.0, 0.0, 0.0), (math.pi, 0.0, 0.0), (0.7, -0.2, 1.3), (-2.0, 3.0, -0.5)])
def test_jacobians_match_the_closed_form_within_their_stated_error(f, method, theta, rate, u):
    found = nl.jacobians(nl.NonlinearDelaySystem(f, 2, [0.4]), [theta, rate], [u], t=1.0)
    A, B = exact(theta, u)
    assert found.method == method
    error = max(np.abs(found.A - A).max(), np.abs(found.B - B).max())
    assert error <= found.error
    assert found.error < (1e-14 if method == "complex step" else 1e-7)  # and the statement is useful
    np.testing.assert_allclose(found.residual, f(1.0, [theta, rate], [u]))


def test_complex_step_is_exact_for_a_polynomial_and_differences_nearly_so():
    def cubic(t, x, u):
        return np.array([x[0] ** 3 - 2 * x[0] * x[1] + u[0], x[1] * u[1] ** 2])

    plant = nl.NonlinearDelaySystem(cubic, 2, [0.1, 0.2])
    z = ([1.5, -2.0], [0.3, 4.0])
    A = np.array([[3 * 1.5 ** 2 + 4.0, -3.0], [0.0, 16.0]])
    B = np.array([[1.0, 0.0], [0.0, 2 * -2.0 * 4.0]])
    found = nl.jacobians(plant, *z)
    np.testing.assert_allclose(found.A, A, rtol=1e-15)
    np.testing.assert_allclose(found.B, B, rtol=1e-15)


def test_linearize_keeps_delays_and_names_and_is_the_jacobian():
    plant = nl.NonlinearDelaySystem(pendulum, 2, [0.4], states=["angle", "rate"], inputs=["torque"])
    model = linpred.linearize(plant, [math.pi, 0.0], [0.0])
    A, B = exact(math.pi, 0.0)
    np.testing.assert_allclose(model.A, A, atol=1e-7)
    np.testing.assert_allclose(model.B, B, atol=1e-7)
    assert model.delays.tolist() == [0.4] and model.state_labels == ("angle", "rate")
    assert model.input_labels == ("torque",)


def test_a_time_varying_plant_is_linearized_at_the_given_time():
    plant = nl.NonlinearDelaySystem(lambda t, x, u: [math.cos(t) * x[0] + u[0]], 1, [0.0])
    assert linpred.linearize(plant, [0.0], [0.0], t=math.pi).A[0, 0] == pytest.approx(-1.0, abs=1e-9)


def test_a_point_that_is_not_an_equilibrium_is_refused():
    plant = nl.NonlinearDelaySystem(pendulum, 2, [0.4])
    with pytest.raises(ValueError, match=r"`x_eq`, `u_eq` must be an equilibrium, f\(t, x_eq, u_eq\) = 0; found "
                                         r"f = \[0, 4.70316\] \(largest 4.7\)\. A linear plant cannot hold the "
                                         r"offset: solve f = 0 first"):
        linpred.linearize(plant, [0.5, 0.0], [0.0])
    assert nl.jacobians(plant, [0.5, 0.0], [0.0]).residual[1] == pytest.approx(9.81 * math.sin(0.5))


@pytest.mark.parametrize("f, where", [
    (lambda t, x, u: [abs(x[0]) + u[0]], r"x_eq\[0\] = 0"),
    (lambda t, x, u: [x[0] + max(u[0], 0.0)], r"u_eq\[0\] = 0"),
    (lambda t, x, u: [x[0] + (1.0 if x[0] > 0 else 0.0) * x[0] + u[0]], r"x_eq\[0\] = 0"),
])
def test_a_kink_is_not_differentiated(f, where):
    with pytest.raises(ValueError, match=rf"`f` is not differentiable at the point in the direction of {where}: "
                                         r"component 0 has one-sided slopes .* which do not come together as the "
                                         r"step halves"):
        nl.jacobians(nl.NonlinearDelaySystem(f, 1, [0.1]), [0.0], [0.0])


def test_a_smooth_function_near_a_kink_is_differentiated():
    found = nl.jacobians(nl.NonlinearDelaySystem(lambda t, x, u: [abs(x[0]) + u[0]], 1, [0.1]), [0.1], [0.0])
    assert found.A[0, 0] == pytest.approx(1.0, abs=found.error)


def test_a_function_that_is_not_finite_is_named():
    plant = nl.NonlinearDelaySystem(lambda t, x, u: [math.log(x[0]) + u[0]], 1, [0.1])
    with pytest.raises(ValueError, match=r"`f` must be finite at the point to differentiate it; at \[0, 0\] \(x then "
                                         r"u, t=0\) it raised ValueError \(math domain error\)"):
        nl.jacobians(plant, [0.0], [0.0])
    with pytest.raises(ValueError, match=r"`f` must return finite values; f\(t=0, x=\[0\], u=\[0\]\)"):
        nl.jacobians(nl.NonlinearDelaySystem(lambda t, x, u: [np.log(x[0]) + u[0]], 1, [0.1]), [0.0], [0.0])
    near = nl.NonlinearDelaySystem(lambda t, x, u: [1 / (x[0] - 1e-7) if x[0] > 1e-7 else np.inf], 1, [0.1])
    with pytest.raises(ValueError, match=r"`f` must be finite near the point to differentiate it; at \[.*\] \(x then "
                                         r"u, t=0\) it returned"):
        nl.jacobians(near, [1e-7 + 1e-9], [0.0])


@pytest.mark.parametrize("args, error, match", [
    ((linpred.DelaySystem([[0.0]], [[1.0]], [0.1]), [0.0], [0.0]), TypeError,
     r"`plant` must be a linpred.nonlinear.NonlinearDelaySystem; found DelaySystem\. A DelaySystem is linear"),
    ((nl.NonlinearDelaySystem(pendulum, 2, [0.4]), [0.0], [0.0]), ValueError,
     r"`x_eq` must have shape \(2,\); found \(1,\)\. Give the equilibrium state"),
    ((nl.NonlinearDelaySystem(pendulum, 2, [0.4]), [0.0, 0.0], [0.0, 1.0]), ValueError,
     r"`u_eq` must have shape \(1,\); found \(2,\)"),
    ((nl.NonlinearDelaySystem(pendulum, 2, [0.4]), [0.0, math.nan], [0.0]), ValueError, r"`x_eq` must be finite"),
])
def test_bad_arguments_are_named(args, error, match):
    with pytest.raises(error, match=match):
        linpred.linearize(*args)


@pytest.mark.parametrize("t, match", [(math.nan, r"`t` must be finite; found nan\.$"), (math.inf, r"found inf\.$"),
                                      ([0.0, 1.0], r"`t` must have shape \(\); found \(2,\)")])
def test_a_bad_time_is_named(t, match):
    """A scalar argument that is not finite was an IndexError inside the validator."""
    with pytest.raises(ValueError, match=match):
        linpred.linearize(nl.NonlinearDelaySystem(pendulum, 2, [0.4]), [0.0, 0.0], [0.0], t=t)
