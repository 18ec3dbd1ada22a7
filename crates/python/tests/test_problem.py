"""roadrec.Problem: the system roadrec integrates, solved by scipy's integrators and by
roadrec's, and compared with the command line's ``roadrec problem``."""

import json
import subprocess

import numpy as np
import pytest

import roadrec

from test_roadrec import cli, cli_binary, read_csv

scipy_integrate = pytest.importorskip("scipy.integrate")


def relative_rms(a, b):
    return np.sqrt(np.mean((a - b) ** 2)) / np.sqrt(np.mean(b**2))


@pytest.fixture(scope="module")
def road():
    # 0.25 s at 10 m/s: the corner's ride and wheel-hop modes and every sample's kink
    return roadrec.road.generate(road_class="C", length_m=2.5, seed=1)


def test_scipy_radau_on_the_macpherson_corner_meets_roadrecs_reference(road):
    p = roadrec.problem(road, model="macpherson")
    assert p.kind == "simulation" and p.n == len(p.state_names) == len(p.y0)
    assert np.all(p.mass == 1.0)
    reference = p.solve()
    sol = scipy_integrate.solve_ivp(p.fun, (0, p.t_end), p.y0, method="Radau", jac=p.jac, t_eval=p.t_eval, rtol=1e-8, atol=p.atol(1e-8))
    assert sol.status == 0, sol.message
    out = p.outputs(sol.t, sol.y)
    # Radau IIA at rtol 1e-8 against BDF at 1e-10 (velocities at atol): measured 5.0e-7 and
    # 4.7e-7 of the body and wheel accelerations' RMS; the bound leaves a factor of 20
    for name in ("body_acc_mps2", "wheel_acc_mps2"):
        assert relative_rms(out[name], reference[name]) < 1e-5, name
    # the road column is the held road: exact at the samples
    assert np.array_equal(out["road_m"], reference["road_m"])
    counts = p.counts
    assert counts["rhs"] == sol.nfev and counts["jacobians"] == sol.njev
    assert counts["rhs_in_jacobians"] == 2 * p.n * sol.njev


def test_roadrecs_fixed_step_radau_on_the_macpherson_corner(road):
    p = roadrec.problem(road, model="macpherson")
    reference = p.solve()
    radau = p.solve("radau", rtol=1e-8)
    # three fixed steps per sample interval, no error test
    stats = json.loads(radau["statistics"]) if isinstance(radau["statistics"], str) else radau["statistics"]
    assert stats["number_of_steps"] == 3 * (p.samples - 1)
    assert stats["number_of_error_test_failures"] == 0
    # against BDF at 1e-10: the stiff bushing modes, damped rather than followed by the fixed
    # steps, set the error; measured 2.8e-6 and 1.5e-6 of the body and wheel accelerations' RMS
    # over these 0.25 s, and the bound leaves a factor of 10
    for name in ("body_acc_mps2", "wheel_acc_mps2"):
        assert relative_rms(radau[name], reference[name]) < 3e-5, name
    with pytest.raises(ValueError, match="radau steps the sample intervals"):
        p.solve("radau", free_steps=True)


def test_the_reference_and_the_description_are_the_command_lines(road, tmp_path):
    path = tmp_path / "road.csv"
    roadrec.road.generate(road_class="C", length_m=2.5, seed=1, out=str(path))
    by_cli = cli("problem", "--model", "macpherson", "--road", str(path), "--out", str(tmp_path / "ref.csv"))
    p = roadrec.problem(path, model="macpherson")
    for key in ("kind", "states", "state_names", "mass_diagonal", "initial_state", "absolute_tolerances", "channels", "samples", "rate_hz"):
        assert p.description[key] == by_cli[key], key
    reference = p.solve()
    assert reference["statistics"] == by_cli["statistics"]
    # the CSV holds 13 significant digits
    for name, column in read_csv(tmp_path / "ref.csv").items():
        np.testing.assert_allclose(reference[name], column, rtol=1e-12, atol=0, err_msg=name)


def test_the_pair_through_scipy_recovers_the_road(road):
    p = roadrec.problem(road, test_model="quarter-car", recovery_model="quarter-car")
    assert p.kind == "cosimulation" and p.state_names[-1] == "road_m"
    sol = scipy_integrate.solve_ivp(p.fun, (0, p.t_end), p.y0, method="BDF", jac=p.jac, t_eval=p.t_eval, rtol=1e-8, atol=p.atol(1e-8))
    assert sol.status == 0, sol.message
    out = p.outputs(sol.t, sol.y)
    reference = p.solve(rtol=1e-10)
    # the recovered road as roadrec's own integrator has it: scipy's BDF at 1e-8 against
    # roadrec's at 1e-10, measured 1.4e-5 of the road's RMS
    assert relative_rms(out["road_m"], reference["road_m"]) < 2e-4
    # and the road itself (thesis gains, 0.25 s: measured 1.6e-7 m through scipy, 2.6e-10 m
    # through roadrec at 1e-10)
    assert np.max(np.abs(out["road_m"] - out["road_true_m"])) < 1e-5
    dae = roadrec.problem(road, test_model="quarter-car", formulation="dae")
    assert list(dae.mass) == [1.0] * (dae.n - 1) + [0.0]


def test_bad_input_is_refused_with_the_command_lines_message(road):
    with pytest.raises(ValueError, match="unknown model 'no-such-model'"):
        roadrec.problem(road, model="no-such-model")
    with pytest.raises(ValueError, match="give one or the other"):
        roadrec.problem(road, model="quarter-car", test_model="quarter-car")
    p = roadrec.problem(road, model="quarter-car")
    with pytest.raises(ValueError, match="y: 3 values, the problem needs 4"):
        p.fun(0.0, np.zeros(3))
    by_cli = subprocess.run([cli_binary(), "problem", "--model", "no-such-model", "--road", "x.csv"], capture_output=True, text=True)
    assert by_cli.returncode == 2
    json.dumps(p.description)
