"""Boltzmann superposition of a Kelvin–Voigt element under a sampled load history.

A KV element of stiffness k and retardation time tau obeys tau*y' + y = F(t),
with the element's displacement x = y / k. Between two samples the load is taken
as linear (first-order hold), which makes the update exact for that load:

    a   = exp(-h / tau),  h = t[n] - t[n-1]
    y_n = a*y_{n-1} + F_n - a*F_{n-1} - (F_n - F_{n-1}) * (tau / h) * (1 - a)

It is O(n) and unconditionally stable for any h / tau, so a 100 000-sample
history costs well under a millisecond. The element starts unloaded (y = 0) at
the first sample, so a first sample that already carries load is a step applied
at that instant, the same as the closed-form step response.
"""

import math

import numpy as np
from numba import njit

__all__ = ["kv_history", "prony_history"]


@njit(cache=True)
def _kv_history(t, force, tau, out):
    out[0] = 0.0
    for n in range(1, t.shape[0]):
        h = t[n] - t[n - 1]
        r = h / tau
        a = math.exp(-r)
        one_minus_a = -math.expm1(-r)
        # (1 - a) * tau / h, written to stay accurate when h << tau
        ramp = one_minus_a / r if r > 1e-8 else 1.0 - 0.5 * r
        f0, f1 = force[n - 1], force[n]
        out[n] = a * out[n - 1] + f1 - a * f0 - (f1 - f0) * ramp
    return out


def kv_history(t, force, tau):
    """Displacement times stiffness (y = k*x) [N] of a KV element with retardation
    time ``tau`` [s] under the sampled load ``force`` [N] at times ``t`` [s]."""
    t = np.ascontiguousarray(t, dtype=np.float64)
    force = np.ascontiguousarray(force, dtype=np.float64)
    return _kv_history(t, force, float(tau), np.empty_like(t))


@njit(cache=True)
def _prony_history(t, force, taus, compliances, out):
    y = np.zeros(taus.shape[0])
    out[0] = 0.0
    for n in range(1, t.shape[0]):
        h = t[n] - t[n - 1]
        f0, f1 = force[n - 1], force[n]
        total = 0.0
        for j in range(taus.shape[0]):
            r = h / taus[j]
            a = math.exp(-r)
            one_minus_a = -math.expm1(-r)
            ramp = one_minus_a / r if r > 1e-8 else 1.0 - 0.5 * r
            y[j] = a * y[j] + f1 - a * f0 - (f1 - f0) * ramp
            total += compliances[j] * y[j]
        out[n] = total
    return out


def prony_history(t, force, taus, compliances):
    """Displacement [m] of Kelvin–Voigt elements in series, retardation times ``taus``
    [s] and compliances ``compliances`` [m/N] (a Prony series, a discretized spectrum),
    under the sampled load ``force`` [N] at times ``t`` [s]: the sum of
    :func:`kv_history` times the compliances, in one pass."""
    t = np.ascontiguousarray(t, dtype=np.float64)
    force = np.ascontiguousarray(force, dtype=np.float64)
    return _prony_history(t, force, np.ascontiguousarray(taus, dtype=np.float64),
                          np.ascontiguousarray(compliances, dtype=np.float64),
                          np.empty_like(t))
