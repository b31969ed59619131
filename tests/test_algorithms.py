"""Coupling-iteration accelerators on linear fixed-point problems x = A x + b."""
import numpy as np
import pytest

from couplet.interface.algorithms import (ALGORITHMS, IQNILS, Aitken, Checkpoint, ConvergenceMonitor, FixedRelaxation,
                                         NotConverging, relative_residual)


def problem(n, seed=0, lo=-0.99, hi=0.9):
    """A symmetric A with eigenvalues in [lo, hi]: like a Dirichlet-Neumann iteration whose
    error modes alternate in sign (lo near -1) and relax slowly (hi near 1)."""
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    a = q @ np.diag(np.linspace(lo, hi, n)) @ q.T
    b = rng.normal(size=n)
    return a, b, np.linalg.solve(np.eye(n) - a, b)


def iterate(acc, a, b, tol=1e-10, x0=None, maxit=5000):
    """Updates until converged; returns (number of updates, final fx)."""
    x = np.zeros(len(b)) if x0 is None else x0
    acc.new_window()
    for k in range(maxit):
        fx = a @ x + b
        if relative_residual(x, fx) <= tol:
            return k, fx
        x = acc.update(x, fx)
    raise AssertionError(f"{acc!r} did not converge in {maxit} iterations")


@pytest.mark.parametrize("n", [2, 20])
def test_ranking_and_all_converge_to_the_solution(n):
    a, b, xs = problem(n)
    its = {}
    for name, acc in (("fixed", FixedRelaxation(0.5)), ("aitken", Aitken(0.5)), ("iqn-ils", IQNILS(0.5))):
        its[name], fx = iterate(acc, a, b)
        np.testing.assert_allclose(fx, xs, rtol=0, atol=1e-7 * np.abs(xs).max())
    assert its["iqn-ils"] < its["aitken"] < its["fixed"], its


@pytest.mark.parametrize("n", [1, 5, 20])
def test_iqn_ils_linear_problem_in_at_most_n_plus_1_iterations(n):
    a, b, xs = problem(n, seed=n, lo=-2.0, hi=0.95)  # plain fixed point diverges here
    k, fx = iterate(IQNILS(0.3), a, b, tol=1e-12)
    assert k <= n + 1
    np.testing.assert_allclose(fx, xs, rtol=0, atol=1e-9 * np.abs(xs).max())


def test_aitken_factor_follows_the_formula():
    acc = Aitken(0.4)
    acc.new_window()
    x0, f0 = np.array([0.0, 1.0]), np.array([2.0, -1.0])      # r0 = (2, -2)
    x1 = acc.update(x0, f0)
    np.testing.assert_allclose(x1, [0.8, 0.2])
    assert acc.omega == 0.4
    f1 = np.array([1.8, 0.7])                                 # r1 = (1.0, 0.5), r1 - r0 = (-1, 2.5)
    x2 = acc.update(x1, f1)
    omega1 = -0.4 * (2 * -1 + -2 * 2.5) / (1 + 2.5 ** 2)      # -w0 r0.(r1 - r0) / |r1 - r0|^2
    assert acc.omega == pytest.approx(omega1, rel=1e-15)
    np.testing.assert_allclose(x2, x1 + omega1 * np.array([1.0, 0.5]))
    acc.new_window()                                          # the first iteration of a window: omega0
    np.testing.assert_allclose(acc.update(x0, f0), [0.8, 0.2])
    assert acc.omega == 0.4


def test_iqn_ils_reuse_of_earlier_windows():
    a, b, _ = problem(10, seed=3)
    fresh, reused = IQNILS(0.5), IQNILS(0.5, reuse=2)
    first = [iterate(fresh, a, b * s)[0] for s in (1.0, 1.1, 1.2)]
    second = [iterate(reused, a, b * s)[0] for s in (1.0, 1.1, 1.2)]
    assert first[0] == second[0] and all(k == first[0] for k in first)
    assert max(second[1:]) <= 3 < first[0]                    # the Jacobian carried over
    assert reused.columns() <= 10


def test_iqn_ils_filters_dependent_columns():
    acc = IQNILS(0.5, filter=1e-6)
    acc.new_window()
    x = np.array([1.0, 2.0, 3.0])
    for s in (1.0, 2.0, 3.0, 4.0):        # residuals all along one direction: one useful column
        acc.update(x * s, x * s + np.array([1.0, 0.0, 0.0]) * s)
    assert acc.columns() == 1


def test_convergence_measure_is_relative_l2():
    x, fx = np.array([1.0, 1.0]), np.array([1.0, 1.0 + 1e-6])
    assert relative_residual(x, fx) == pytest.approx(1e-6 / np.hypot(1.0, 1.0 + 1e-6), rel=1e-9)
    assert ConvergenceMonitor("w", 1e-6, 5).check(relative_residual(x, fx))
    assert not ConvergenceMonitor("w", 1e-7, 5).check(relative_residual(x, fx))
    assert relative_residual(np.zeros(3), np.zeros(3)) == 0.0   # zero data: converged, no 0/0


def test_checkpoint_restores_deep_copies():
    class State:
        u = np.zeros(3)
        t = 0.0
    s = State()
    cp = Checkpoint(s, ["u", "t"])
    cp.save()
    s.u[:] = 5.0
    s.t = 1.0
    cp.restore()
    assert s.t == 0.0 and not s.u.any()
    s.u[0] = 1.0
    cp.restore()                           # restorable again: the saved copy was not aliased
    assert not s.u.any()
    with pytest.raises(AttributeError):
        Checkpoint(s, ["v"])


def test_convergence_monitor_stops_every_bad_iteration():
    m = ConvergenceMonitor("case X: method", 1e-6, 50)
    assert not m.check(1.0) and m.check(1e-7) and m.iterations == 2
    with pytest.raises(NotConverging, match="case X: method: diverged.*iteration 3"):
        m = ConvergenceMonitor("case X: method", 1e-6, 50)
        for v in (1.0, 10.0, 1e5):
            m.check(v)
    with pytest.raises(NotConverging, match="stagnated.*iteration 11"):
        m = ConvergenceMonitor("case X: method", 1e-6, 50)
        for _ in range(20):
            m.check(0.5)
    with pytest.raises(NotConverging, match="not converged after 5 iterations"):
        m = ConvergenceMonitor("case X: method", 1e-6, 5)
        for k in range(5):
            m.check(0.5 ** k)
    with pytest.raises(NotConverging, match="nan"):
        ConvergenceMonitor("case X: method", 1e-6, 5).check(float("nan"))


@pytest.mark.parametrize("bad", [0.0, -0.5, 1.5, float("nan")])
def test_bad_relaxation_raises(bad):
    for cls in (FixedRelaxation, Aitken, IQNILS):
        with pytest.raises(ValueError, match=r"in \(0, 1\]"):
            cls(bad)


def test_bad_parameters_and_shapes():
    with pytest.raises(ValueError, match="reuse"):
        IQNILS(0.5, reuse=-1)
    with pytest.raises(ValueError, match="filter"):
        IQNILS(0.5, filter=0.0)
    with pytest.raises(ValueError, match="same length"):
        Aitken(0.5).update(np.zeros(3), np.zeros(4))
    assert set(ALGORITHMS) == {"fixed", "aitken", "iqn-ils"}
    assert all(ALGORITHMS[k].kind == k for k in ALGORITHMS)
