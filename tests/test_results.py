"""Every result type keeps the promises of the one result base (linpred._result.Result)."""

import copy
import functools
import operator
import pickle

import control
import numpy as np
import pytest

import linpred


def _scalar_loop():
    sys = linpred.DelaySystem([[1.0]], [[1.0]], [0.3])
    return sys, linpred.PredictorFeedback(sys, [[-2.0]], dt=0.1)


def _loop_stability():
    return linpred.loop_stability(*_scalar_loop())


def _mismatch_margin():
    return linpred.mismatch_margin(*_scalar_loop(), step=0.2, limit=0.4, xtol=1e-6)


def _stability_map():
    return linpred.stability_map(*_scalar_loop(), ("delay", [0.0, 3.0]), ("A", [0.0, 0.1]))


def _worst_case_decay():
    return linpred.worst_case_decay(*_scalar_loop(), 0.5)


def _sweep_result():
    return linpred.sweep(functools.partial(operator.mul, 2), [{"a": 1}, 3], errors="return")


def _sweep_failure():
    return linpred.sweep(functools.partial(operator.truediv, 1), [2, 0], errors="return").failures[0]


def _characteristic_roots():
    sys, controller = _scalar_loop()
    return linpred.uncompensated_roots(sys, controller, count=3)


def _delay_margin():
    sys, controller = _scalar_loop()
    return linpred.delay_margin(sys, controller)


def _comparison():
    sys, controller = _scalar_loop()
    return linpred.compare(sys, controller, [1.0], 1.0, count=2)


def _scorecard():
    sys, controller = _scalar_loop()
    pi = linpred.from_control(control.tf([1.0, -0.95], [1.0, -1.0], controller.dt), measures="state")
    return linpred.compare(sys, {"predictor": controller, "PI": pi}, T=1.0, margin=False)


def _decay_report():
    sys, controller = _scalar_loop()
    return linpred.verify_decay(linpred.simulate(sys, controller, [1.0], 2.0))


def _decay_certificate():
    return linpred.decay_certificate(*_scalar_loop())


def _simulation():
    return linpred.simulate(*_scalar_loop(), [1.0], T=1.0)


def _simulation_batch():
    sys, ctrl = _scalar_loop()
    return linpred.simulate(sys, ctrl, [[1.0, -2.0]], T=1.0, disturbance=lambda t: [0.1])


def _jacobians():
    plant = linpred.nonlinear.NonlinearDelaySystem(_pendulum, 2, [0.1])
    return linpred.nonlinear.jacobians(plant, [0.0, 0.0], [0.0])


def _pendulum(t, x, u):
    return [x[1], np.sin(x[0]) + u[0]]


def _c_export():
    import pathlib
    import tempfile

    directory = pathlib.Path(tempfile.gettempdir()) / "linpred-test-results"  # one path: equal by value
    return linpred.export_c(_scalar_loop()[1], directory, dtype="float")


def _observer_c_export():
    import pathlib
    import tempfile

    plant = linpred.DelaySystem([[0.5]], [[1.0]], [0.2], C=[[1.0]], output_delays=[0.1])
    ctrl = linpred.ObserverPredictorFeedback(plant, [[-2.0]], dt=0.1, observer_poles=[-4.0])
    directory = pathlib.Path(tempfile.gettempdir()) / "linpred-test-results-observer"  # one path: equal by value
    return linpred.export_c(ctrl, directory, dtype="float")


def _form_c_export():
    import pathlib
    import tempfile

    plant = linpred.DelaySystem([[-1.0]], [[1.0]], [0.2], C=[[1.0]])
    ctrl = linpred.TrackingFeedback(plant, [[-1.0, 2.0]], 0.1, outputs=0)
    directory = pathlib.Path(tempfile.gettempdir()) / "linpred-test-results-form"  # one path: equal by value
    return linpred.export_c(ctrl, directory, dtype="float")


def _integrator():
    return linpred.DelaySystem([[0.0]], [[1.0]], [0.1])


def _robust_design():
    return linpred.robust_gain(_integrator(), 0.1, decay=0.5)


def _range_design():
    from linpred.design.robust import robust_gain

    return robust_gain(linpred.DelaySystem([[0.0]], [[1.0]], [0.2]), 0.1, delay_range=(0.5, 2.0), decay=1.0)


def _robust_tradeoff():
    return linpred.robust_tradeoff(_integrator(), 0.1, [0.5])


def _abscissa_design():
    return linpred.minimize_abscissa(linpred.DelaySystem([[1.0]], [[1.0]], [0.5]), starts=1)


def _h2_norm():
    return linpred.h2_norm(*_scalar_loop(), outputs="xu")


def _hinf_norm():
    return linpred.hinf_norm(*_scalar_loop())


#: One factory per result type: each returns a fresh, independently computed instance.
def _output_feedback():
    plant = linpred.DelaySystem([[1.0]], [[1.0]], [0.2], C=[[1.0]], output_delays=[0.1])
    ctrl = linpred.ObserverPredictorFeedback(plant, [[-2.0]], 0.1, observer_poles=[-5.0])
    return linpred.simulate(plant, ctrl, [1.0], T=1.0, measurement_noise=np.full((1, 11), 0.01))


def _step_info():
    plant = linpred.DelaySystem([[-1.0]], [[1.0]], [0.2])
    ctrl = linpred.TrackingFeedback(plant, [[-1.0, 2.0]], 0.1, outputs=0)
    return linpred.simulate(plant, ctrl, [0.0], T=5.0, reference=1.0).step_info()


EXAMPLES = {
    "LoopStability": _loop_stability,
    "MismatchMargin": _mismatch_margin,
    "StabilityMap": _stability_map,
    "WorstCaseDecay": _worst_case_decay,
    "SweepResult": _sweep_result,
    "SweepFailure": _sweep_failure,
    "CharacteristicRoots": _characteristic_roots,
    "DelayMargin": _delay_margin,
    "Comparison": _comparison,
    "Scorecard": _scorecard,
    "DecayReport": _decay_report,
    "DecayCertificate": _decay_certificate,
    "SimulationResult": _simulation,
    "SimulationResult (batch)": _simulation_batch,
    "SimulationResult (output feedback)": _output_feedback,
    "Jacobians": _jacobians,
    "CExport": _c_export,
    "ObserverCExport": _observer_c_export,
    "FormCExport": _form_c_export,
    "RobustDesign": _robust_design,
    "RangeDesign": _range_design,
    "RobustTradeoff": _robust_tradeoff,
    "AbscissaDesign": _abscissa_design,
    "H2Norm": _h2_norm,
    "HinfNorm": _hinf_norm,
    "StepInfo": _step_info,
}


def _arrays(value, seen=None):
    """Every NumPy array reachable from a result's fields (also inside tuples, lists and nested results)."""
    seen = set() if seen is None else seen
    if id(value) in seen:
        return
    seen.add(id(value))
    if isinstance(value, np.ndarray):
        yield value
    elif isinstance(value, (tuple, list)):
        for item in value:
            yield from _arrays(item, seen)
    elif isinstance(value, linpred.results.Result):
        for name in value._field_names():
            yield from _arrays(value._value(name), seen)


@pytest.fixture(params=sorted(EXAMPLES), ids=str)
def pair(request):
    factory = EXAMPLES[request.param]
    return factory(), factory()


def test_is_a_result(pair):
    result, _ = pair
    assert isinstance(result, linpred.results.Result)


def test_summary_is_its_string(pair):
    result, _ = pair
    assert isinstance(result.summary, str) and result.summary.strip()
    assert str(result) == result.summary
    assert result._repr_html_().startswith("<pre>")


def test_repr_is_one_short_line(pair):
    result, _ = pair
    text = repr(result)
    assert text.startswith(type(result).__name__ + "(") and "\n" not in text and len(text) <= 240


def test_compares_by_value_without_raising(pair):
    result, twin = pair
    assert result == result and result == twin and not (result != twin)
    assert hash(result) == hash(twin)
    assert result != object() and (result == 1.5) is False
    assert copy.deepcopy(result) == result


def test_arrays_are_read_only(pair):
    result, _ = pair
    for array in _arrays(result):
        assert not array.flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            array[(0,) * array.ndim] = array[(0,) * array.ndim] if array.size else 0


def test_survives_pickling(pair):
    result, _ = pair
    back = pickle.loads(pickle.dumps(result))
    assert back == result
    assert all(not array.flags.writeable for array in _arrays(back))


def _subclasses(cls):
    for sub in cls.__subclasses__():
        yield sub
        yield from _subclasses(sub)


def test_every_result_type_has_an_example_above():
    """A new result type cannot skip these promises: each subclass of the base, in any module, is listed."""
    import importlib
    import pkgutil

    for module in pkgutil.walk_packages(linpred.__path__, "linpred."):
        importlib.import_module(module.name)
    listed = {name.split(" ")[0] for name in EXAMPLES}
    missing = {cls.__name__ for cls in _subclasses(linpred.results.Result)} - listed
    assert not missing, f"result types without an example in EXAMPLES: {sorted(missing)}"
