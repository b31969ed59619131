"""Multi-layer Couette and Poiseuille references (solvers/common/analytic.py) against closed forms and
against an independent finite-volume solve of (eta u')' + f = 0 with a piecewise viscosity."""
import numpy as np
import pytest

from couplet.solvers.common.analytic import (multilayer_channel, multilayer_channel_coefficients,
                                             multilayer_couette)


def fine_solve(h, eta, f, u_bottom, u_top, per_unit=400):
    """Finite volumes on nodes that fall on every interface: faces carry the layer's eta, a node's
    control volume the mean of its two half cells' force. Dense numpy solve, second order."""
    edges = np.concatenate([[0.0], np.cumsum(h)])
    ys = [np.linspace(a, b, int(round((b - a) * per_unit)) + 1) for a, b in zip(edges[:-1], edges[1:])]
    y = np.concatenate([ys[0]] + [yy[1:] for yy in ys[1:]])
    dy = np.diff(y)
    mid = 0.5 * (y[1:] + y[:-1])
    layer = np.searchsorted(edges, mid) - 1
    eta_face, f_cell = np.asarray(eta, float)[layer], np.asarray(f, float)[layer]
    n = len(y)
    A, b = np.zeros((n, n)), np.zeros(n)
    A[0, 0], b[0], A[-1, -1], b[-1] = 1.0, u_bottom, 1.0, u_top
    for i in range(1, n - 1):
        wl, wr = eta_face[i - 1] / dy[i - 1], eta_face[i] / dy[i]
        A[i, i - 1], A[i, i], A[i, i + 1] = wl, -(wl + wr), wr
        b[i] = -0.5 * (f_cell[i - 1] * dy[i - 1] + f_cell[i] * dy[i])
    return y, np.linalg.solve(A, b)


def test_single_layer_closed_forms():
    y = np.linspace(0.0, 2.0, 41)
    assert np.allclose(multilayer_couette(y, [2.0], [0.7], u_top=3.0), 1.5 * y, atol=1e-14)
    f, eta, H = 0.4, 0.9, 2.0
    assert np.allclose(multilayer_channel(y, [H], [eta], f), f / (2 * eta) * y * (H - y), atol=1e-14)
    # Couette plus Poiseuille, moving walls
    expect = 0.5 + (2.0 - 0.5) * y / H + f / (2 * eta) * y * (H - y)
    assert np.allclose(multilayer_channel(y, [H], [eta], f, u_bottom=0.5, u_top=2.0), expect, atol=1e-13)


def test_two_equal_layers_are_one_layer():
    y = np.linspace(0.0, 3.0, 61)
    assert np.allclose(multilayer_couette(y, [1.0, 2.0], [0.5, 0.5], 2.0), multilayer_couette(y, [3.0], [0.5], 2.0))
    assert np.allclose(multilayer_channel(y, [1.0, 2.0], [0.5, 0.5], [0.3, 0.3]),
                       multilayer_channel(y, [3.0], [0.5], 0.3), atol=1e-14)


def test_two_layer_couette_stress_and_interface_velocity():
    h, eta, U = [1.0, 3.0], [2.0, 0.5], 1.0
    tau = U / (1.0 / 2.0 + 3.0 / 0.5)                      # U / sum(h_i / eta_i) = 1 / 6.5
    assert multilayer_couette(1.0, h, eta, U) == pytest.approx(tau * 0.5)
    y = np.array([0.25, 0.75, 1.5, 3.9])
    slope = np.gradient(multilayer_couette(np.array([0.2, 0.3, 1.4, 1.6]), h, eta, U), [0.2, 0.3, 1.4, 1.6])
    assert slope[0] == pytest.approx(tau / 2.0) and slope[-1] == pytest.approx(tau / 0.5)
    assert multilayer_couette(4.0, h, eta, U) == pytest.approx(U)
    # the linear system without forcing gives the same profile
    assert np.allclose(multilayer_channel(y, h, eta, 0.0, u_top=U), multilayer_couette(y, h, eta, U), atol=1e-14)


def test_stress_is_continuous_and_balances_the_force():
    """eta du/dy is continuous at the interfaces and falls by f_i h_i across each layer."""
    h, eta, f = np.array([1.0, 2.0, 0.5]), np.array([1.0, 0.3, 2.0]), np.array([0.2, 1.0, -0.4])
    c = multilayer_channel_coefficients(h, eta, f, u_bottom=0.1, u_top=-0.2)
    stress_bottom = eta * c[:, 1]
    stress_top = eta * (2 * c[:, 0] * h + c[:, 1])
    assert np.allclose(stress_top[:-1], stress_bottom[1:], atol=1e-13)
    assert np.allclose(stress_bottom - stress_top, f * h, atol=1e-13)


@pytest.mark.parametrize("f,u_top", [([0.0, 0.0, 0.0], 1.0), ([1.0, 1.0, 1.0], 0.0), ([0.5, -1.0, 2.0], 0.7)])
def test_three_layers_against_a_fine_finite_volume_solve(f, u_top):
    h, eta = [1.0, 2.0, 1.5], [1.0, 0.25, 3.0]
    y, u_fd = fine_solve(h, eta, f, 0.2, u_top)
    u = multilayer_channel(y, h, eta, f, u_bottom=0.2, u_top=u_top)
    scale = np.max(np.abs(u))
    assert np.max(np.abs(u - u_fd)) < 1e-8 * scale
    if not any(f):
        assert np.allclose(multilayer_couette(y, h, eta, u_top, u_bottom=0.2), u_fd, atol=1e-10)


def test_bad_layers_are_refused():
    with pytest.raises(ValueError, match="equal numbers"):
        multilayer_couette(0.5, [1.0, 2.0], [1.0])
    with pytest.raises(ValueError, match="all > 0"):
        multilayer_channel(0.5, [1.0], [-1.0])
