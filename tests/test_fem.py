"""FEM solver (scikit-fem): convergence orders on several meshes, exactness, boundary data, config errors."""
import numpy as np
import pytest

from couplet.run.case import from_dict, load_case
from couplet.interface.errors import ConfigError
from couplet.solvers.fem.expr import Expression, ExpressionError
from couplet.solvers.fem.mesh import rectangle
from couplet.solvers.fem.problem import BC, Discretization, ScalarFEM, ThetaStepper, solve_steady
from couplet.run.twin import run_inprocess

E = Expression
U2 = E("sin(pi*x)*cos(pi*y) + x*y")


def grad_u2(x, t):
    return np.array([np.pi * np.cos(np.pi * x[0]) * np.cos(np.pi * x[1]) + x[1],
                     -np.pi * np.sin(np.pi * x[0]) * np.sin(np.pi * x[1]) + x[0]])


def orders(errors):
    e = np.asarray(errors)
    return np.log2(e[:-1] / e[1:])


@pytest.mark.parametrize("kind", ["tri", "quad"])
@pytest.mark.parametrize("order", [1, 2])
def test_poisson_convergence_with_dirichlet_neumann_robin(kind, order):
    """L2 order p+1 and H1 order p on 3 meshes; Dirichlet left/bottom, Neumann top, Robin right."""
    bcs = {"left": BC("dirichlet", U2), "bottom": BC("dirichlet", U2),
           "top": BC("neumann", E("x")),                                  # du/dy at y = 1
           "right": BC("robin", E("-pi*cos(pi*y) + y + 2*x*y"), 2.0)}     # du/dx + 2u at x = 1
    l2, h1 = [], []
    for n in (4, 8, 16):
        fem = ScalarFEM(rectangle(kind, (0, 1), n, (0, 1), n), kind, order)
        u, _ = solve_steady(Discretization(fem, bcs, E("2*pi**2*sin(pi*x)*cos(pi*y)")))
        err = fem.errors(u, U2, 0.0, grad_u2)
        l2.append(err["l2"])
        h1.append(err["h1"])
    assert orders(l2)[-1] == pytest.approx(order + 1, abs=0.15)
    assert orders(h1)[-1] == pytest.approx(order, abs=0.15)
    assert l2[-1] < (6e-3 if order == 1 else 1e-4)


@pytest.mark.parametrize("order", [1, 2])
def test_poisson_1d_convergence(order):
    ue = E("sin(2*x) + x")
    l2 = []
    for n in (8, 16, 32):
        fem = ScalarFEM(rectangle("line", (0, 1), n), "line", order)
        disc = Discretization(fem, {"left": BC("dirichlet", ue), "right": BC("neumann", E("2*cos(2*x) + 1"))},
                              E("4*sin(2*x)"))
        l2.append(fem.errors(solve_steady(disc)[0], ue)["l2"])
    assert orders(l2)[-1] == pytest.approx(order + 1, abs=0.1)


@pytest.mark.parametrize("kind", ["tri", "quad"])
@pytest.mark.parametrize("theta", [1.0, 0.5])
def test_heat_manufactured_linear_in_time_is_exact_for_order_2(kind, theta):
    c = {"alpha": 3.0, "beta": 1.2}
    ue = E("1 + x**2 + alpha*y**2 + beta*t", c)
    fem = ScalarFEM(rectangle(kind, (0, 2), 6, (0, 1), 3), kind, 2)
    step = ThetaStepper(Discretization(fem, {n: BC("dirichlet", ue) for n in fem.boundary_names},
                                       E("beta - 2 - 2*alpha", c)), 0.1, theta)
    u, t = fem.interpolate(ue, 0.0), 0.0
    for _ in range(10):
        u, t = step.step(u, t), t + 0.1
    assert np.max(np.abs(u - fem.interpolate(ue, t))) < 1e-12
    assert fem.errors(u, ue, t)["l2"] < 1e-12
    order1 = ScalarFEM(rectangle(kind, (0, 2), 6, (0, 1), 3), kind, 1)   # P1 cannot represent y^2
    step1 = ThetaStepper(Discretization(order1, {n: BC("dirichlet", ue) for n in order1.boundary_names},
                                        E("beta - 2 - 2*alpha", c)), 0.1, theta)
    u1 = step1.step(order1.interpolate(ue, 0.0), 0.0)
    assert order1.errors(u1, ue, 0.1)["l2"] > 1e-3


@pytest.mark.parametrize("theta, expected", [(1.0, 1.0), (0.5, 2.0)])
def test_heat_time_order_euler_1_crank_nicolson_2(theta, expected):
    ue = E("exp(-pi**2*t)*sin(pi*x)")
    fem = ScalarFEM(rectangle("line", (0, 1), 64), "line", 2)
    disc = Discretization(fem, {"left": BC("dirichlet", E("0")), "right": BC("dirichlet", E("0"))})
    errs = []
    for steps in (5, 10, 20):
        dt = 0.1 / steps
        stepper = ThetaStepper(disc, dt, theta)
        u = fem.interpolate(ue, 0.0)
        for n in range(steps):
            u = stepper.step(u, n * dt)
        errs.append(fem.errors(u, ue, 0.1)["l2"])
    assert orders(errs)[-1] == pytest.approx(expected, abs=0.1)


def test_heat_with_neumann_and_robin_data_in_time():
    """Time-dependent Neumann (right) and Robin (top) data, implicit Euler, P2: exact for u linear in t."""
    c = {"beta": 0.7}
    ue = E("1 + x**2 - y**2 + beta*t", c)     # harmonic in space
    fem = ScalarFEM(rectangle("tri", (0, 1), 4, (0, 1), 4), "tri", 2)
    bcs = {"left": BC("dirichlet", ue), "bottom": BC("dirichlet", ue), "right": BC("neumann", E("2*x")),
           "top": BC("robin", E("-2*y + 0.5*(1 + x**2 - y**2 + beta*t)", c), 0.5)}
    step = ThetaStepper(Discretization(fem, bcs, E("beta", c)), 0.05, 1.0)
    u, t = fem.interpolate(ue, 0.0), 0.0
    for _ in range(4):
        u, t = step.step(u, t), t + 0.05
    assert np.max(np.abs(u - fem.interpolate(ue, t))) < 1e-12


def test_consistent_flux_of_a_dirichlet_boundary_is_exact():
    c = {"alpha": 3.0}
    ue = E("1 + x**2 + alpha*y**2", c)
    fem = ScalarFEM(rectangle("tri", (0, 1), 4, (0, 1), 4), "tri", 2)
    disc = Discretization(fem, {n: BC("dirichlet", ue) for n in fem.boundary_names}, E("-2 - 2*alpha", c))
    u, _ = solve_steady(disc)
    r = disc.A0 @ u - disc.load(0.0)
    q = disc.trace_flux("right", r)           # du/dx = 2x = 2 on x = 1, corners extrapolated
    assert np.allclose(q, 2.0, atol=1e-11)


def test_expressions_are_checked():
    assert Expression("alpha*x + t", {"alpha": 2.0})(np.array([[1.0, 2.0]]), 0.5).tolist() == [2.5, 4.5]
    for bad, msg in [("__import__('os')", "unknown function"), ("x.real", "Attribute"), ("alhpa*x", "unknown name"),
                     ("x +", "cannot parse"), ("[x]", "List")]:
        with pytest.raises(ExpressionError, match=msg):
            Expression(bad, {"alpha": 1.0})


SINGLE = {
    "run": {"t_end": 0.5, "dt_comm": 0.1},
    "domains": {"plate": {"solver": "fem", "params": {
        "equation": "heat", "order": 2, "exact": "1 + x**2 + alpha*y**2 + beta*t", "source": "beta - 2 - 2*alpha",
        "problem": {"alpha": 3.0, "beta": 1.2}, "mesh": {"kind": "quad", "x": [0.0, 2.0], "nx": 4, "ny": 2},
        "boundary": {"top": {"kind": "neumann", "value": "2*alpha*y"}}}}},
}


def test_single_domain_program_in_process(tmp_path):
    case = from_dict(SINGLE, "fem-single", "single.toml")
    metrics = run_inprocess(case, tmp_path)["plate"]
    assert metrics["max_error"] < 1e-12 and metrics["l2_error"] < 1e-12
    assert (tmp_path / "plate" / "fields.h5").is_file()


@pytest.mark.parametrize("override, key", [
    ("domains.left.params.boundary.rigth.kind='dirichlet'", "boundary: unknown boundary 'rigth' (did you mean 'right'?)"),
    ("domains.left.params.order=3", "params.order: must be 1 or 2"),
    ("domains.left.params.mesh.kind='hex'", "params.mesh.kind: expected one of"),
    ("domains.left.params.exact='exp(x)*sin(pi*yy)'", "unknown name 'yy'"),
    ("domains.left.params.problem.alhpa=2.0", "params.problem: constants ['alhpa'] are used by no expression"),
    ("domains.left.params.coupling.method='multiplikative'", "did you mean 'multiplicative'"),
    ("domains.left.params.coupling.tolerance=0", "coupling.tolerance: must be in (0, 1)"),
])
def test_bad_input_is_a_config_error_naming_the_key(override, key):
    with pytest.raises(ConfigError) as info:
        load_case("schwarz-poisson-2d", [override.replace("'", '"')])
    assert "case.toml" in str(info.value) and key in str(info.value)
