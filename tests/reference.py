"""Slow, obvious versions of the fast code, for the tests to compare against."""

import numpy as np
from scipy.integrate import solve_ivp


def kv_history_ode(t, force, tau):
    """y of tau*y' + y = F(t), F linear between samples, by a tight ODE solve."""

    def rhs(time, y):
        return (np.interp(time, t, force) - y) / tau

    sol = solve_ivp(rhs, (t[0], t[-1]), [0.0], t_eval=t, rtol=1e-10, atol=1e-12,
                    max_step=(t[1] - t[0]) / 4)
    return sol.y[0]
