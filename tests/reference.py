"""Slow, obvious or analytical versions of the fast code, for the tests."""

import math

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq


def kv_history_ode(t, force, tau):
    """y of tau*y' + y = F(t), F linear between samples, by a tight ODE solve."""

    def rhs(time, y):
        return (np.interp(time, t, force) - y) / tau

    sol = solve_ivp(rhs, (t[0], t[-1]), [0.0], t_eval=t, rtol=1e-10, atol=1e-12,
                    max_step=(t[1] - t[0]) / 4)
    return sol.y[0]


def restitution_no_tension(k, c, m_eff):
    """Coefficient of restitution of a linear spring-dashpot contact whose force is
    clipped at zero (the dashpot never pulls), for an under-damped contact.

    The overlap is d(t) = v0/wd e^(-b t) sin(wd t); the contact ends when the force
    k d + c d' (= -m d'') first reaches zero, and e = -d'(t_end)/v0.
    """
    w0 = math.sqrt(k / m_eff)
    beta = c / (2 * m_eff)
    if beta >= w0:
        raise ValueError("over-damped: no rebound")
    wd = math.sqrt(w0**2 - beta**2)

    def accel(t):  # d''/v0
        return math.exp(-beta * t) * (-2 * beta * math.cos(wd * t)
                                      + (beta**2 / wd - wd) * math.sin(wd * t))

    t_end = brentq(accel, 1e-12 / wd, math.pi / wd)
    rate = math.exp(-beta * t_end) * (math.cos(wd * t_end) - beta / wd * math.sin(wd * t_end))
    return -rate


def base_transfer(k, c, m, omega):
    """Overlap amplitude per base amplitude, and its phase, of a mass on a KV contact
    over a base moving y = Y sin(w t): d/Y = m w^2 / (k - m w^2 + i w c)."""
    h = m * omega**2 / (k - m * omega**2 + 1j * omega * c)
    return abs(h), float(np.angle(h))
