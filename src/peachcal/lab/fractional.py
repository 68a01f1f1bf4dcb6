r"""Fractional creep models: the springpot and the chains built on it, through their
continuous retardation spectra.

The springpot (Scott Blair element) of coefficient :math:`c_\alpha` [N s^alpha/m] and
order :math:`0 < \alpha < 1` relates the force to the fractional derivative of the
displacement, :math:`F = c_\alpha\, d^\alpha x / dt^\alpha`: a spring at
:math:`\alpha = 0`, a dashpot at 1. The models (the names of lab/catalogue.SPECTRA;
J(t) [m/N] the creep compliance, t [s]):

- ``springpot``: :math:`J = t^\alpha / (c_\alpha \Gamma(1 + \alpha))`
- ``fractional-kv`` (spring k [N/m] parallel to a springpot,
  :math:`c_\alpha = k \tau_\alpha^\alpha`, :math:`\tau_\alpha` [s]):
  :math:`J = \frac{1}{k}\left(1 - E_\alpha(-(t/\tau_\alpha)^\alpha)\right)`, with the
  Mittag-Leffler function :math:`E_\alpha(z) = \sum_n z^n / \Gamma(\alpha n + 1)`
- ``fractional-maxwell`` (spring k_inst [N/m] in series with a springpot,
  :math:`c_\alpha = k_{inst} \tau_\alpha^\alpha`):
  :math:`J = \frac{1}{k_{inst}}\left(1 + \frac{(t/\tau_\alpha)^\alpha}
  {\Gamma(1 + \alpha)}\right)`
- ``fractional-burgers`` (a free spring k_inst, a fractional KV element k,
  :math:`\tau_\alpha`, :math:`\alpha` and a free dashpot b_flow [N s/m] in series):
  :math:`J = \frac{1}{k_{inst}} + \frac{1}{k}\left(1 - E_\alpha(-(t/\tau_\alpha)^\alpha)
  \right) + \frac{t}{b_{flow}}`

as rheology tools define them (RepTate's and pyRheo's fractional Kelvin–Voigt and
Maxwell, there with moduli and stresses; here with stiffnesses and forces, the
displacement of the specimen under the load).

How. Each springpot term is a continuous spectrum of Kelvin–Voigt elements, exactly:

- the springpot: :math:`t^\alpha/\Gamma(1+\alpha) = \frac{\sin \alpha\pi}{\pi}
  \int (1 - e^{-t/\tau})\, \tau^\alpha\, d\ln\tau`
- the fractional KV element: :math:`1 - E_\alpha(-(t/\tau_\alpha)^\alpha) = \int L(u)
  (1 - e^{-t/\tau})\, du`, :math:`u = \ln(\tau/\tau_\alpha)`,
  :math:`L(u) = \frac{\sin \alpha\pi}{\pi (e^{\alpha u} + 2 \cos \alpha\pi +
  e^{-\alpha u})}`, whose integral from :math:`-\infty` is
  :math:`\frac{1}{\alpha\pi}\left[\arctan\frac{e^{\alpha u} + \cos\alpha\pi}
  {\sin\alpha\pi} - \arctan\frac{\cos\alpha\pi}{\sin\alpha\pi}\right]`

discretized here by Gauss–Legendre nodes (5 per unit of ln tau, finer across the peak of
L for alpha near 1) over the decades the test spans, 5 below its shortest time and 17
above its longest: the modes faster than the grid act as a free spring (their mass
exactly), the slower ones as a free dashpot (their first-order term; the springpot's,
exactly). The compliance is then a Prony series of a few hundred modes, which gives the
response to a measured load history by the Kelvin–Voigt recursion (lab/superposition.py)
as it gives the step response, and the Mittag-Leffler function without a dependency
(pymittagleffler and mlfp exist; mpmath has no Mittag-Leffler function). The
discretization is within 2e-8 of J for 0.1 <= alpha <= 0.95 and 2e-7 at 0.98
(tests/test_22_spectra.py checks it against mpmath's Talbot inversion of the Laplace
transform :math:`s^{\alpha-1}/(s^\alpha + 1)` and the series); the step response of a
springpot alone is its closed form.

DEM mapping: no exact one (the DEM contact holds at most two Kelvin–Voigt elements, a
spring and a dashpot, and a springpot spreads over every decade): calibrate-dem takes
the two-element chain fitted to J(t) over the test (lab/spectrum.dem_approximation).
"""

from dataclasses import dataclass, field
from math import gamma

import numpy as np
from numpy.polynomial.legendre import leggauss
from scipy.integrate import cumulative_trapezoid

from peachcal.lab.catalogue import ELEMENTS, SPECTRA, SPECTRUM_PARAMETERS
from peachcal.lab.superposition import prony_history

__all__ = ["ALPHA_BOUNDS", "FRACTIONAL_MODELS", "FractionalModel", "discrete_spectrum",
           "mittag_leffler"]

#: the order's bounds in a fit: a springpot between a spring and a dashpot
ALPHA_BOUNDS = (0.02, 0.98)
#: Gauss–Legendre nodes per unit of ln tau, and the grid's margins below the shortest
#: and above the longest time [units of ln tau]
_NODES, _BELOW, _ABOVE = 5, 5.0, 17.0
_GL = leggauss(_NODES)


def _edges(lo, hi, peak=None, width=None):
    """Bin edges over [lo, hi] in ln tau: unit bins, and bins of ``width`` within eight
    widths of ``peak`` (a narrow spectrum's)."""
    edges = np.arange(np.floor(lo), hi + 1.0, 1.0)
    if peak is not None and width < 1.0:
        edges = np.r_[edges, peak + np.arange(-8 * width, 8 * width + width / 4, width / 2)]
    edges = np.unique(np.r_[lo, edges[(edges > lo) & (edges < hi)], hi])
    x, w = _GL
    a, b = edges[:-1, None], edges[1:, None]
    return (0.5 * (b - a) * x + 0.5 * (b + a)).ravel(), (0.5 * (b - a) * w).ravel()


def _kv_spectrum(alpha, u):
    """L(u) of the fractional KV element (u = ln(tau/tau_alpha)), written to stay finite."""
    s, c = np.sin(alpha * np.pi), np.cos(alpha * np.pi)
    e = np.exp(-alpha * np.abs(u))
    return s * e / (np.pi * (1.0 + 2.0 * c * e + e * e))


def _kv_cumulative(alpha, u):
    """The integral of L from -inf to u (1 at +inf)."""
    s, c = np.sin(alpha * np.pi), np.cos(alpha * np.pi)
    return float((np.arctan((np.exp(alpha * u) + c) / s) - np.arctan(c / s))
                 / (alpha * np.pi))


def _window(t):
    """(shortest, longest) time lag of the samples ``t`` [s] that the spectrum must hold."""
    t = np.asarray(t, dtype=float)
    span = float(np.max(t) - np.min(t))
    steps = np.diff(np.unique(t))
    short = float(np.min(steps)) if steps.size else span
    positive = t[t > 0]
    if positive.size:
        short = min(short, float(np.min(positive)))
    span = max(span, float(np.max(np.abs(t))))
    return max(short, 1e-12), max(span, 1e-12)


def discrete_spectrum(kind, p, t_short, t_long):
    """The discrete spectrum of a springpot term over the times ``t_short`` to
    ``t_long`` [s]: ``(instant [m/N], taus [s], compliances [m/N], fluidity [1/(N s)])``,
    J(t) = instant + sum compliances (1 - exp(-t/taus)) + fluidity t.

    ``kind``: ``"springpot"`` (``p``: c_alpha [N s^alpha/m], alpha) or ``"kv"`` (the
    fractional Kelvin–Voigt element; ``p``: k [N/m], tau_alpha [s], alpha).
    """
    alpha = float(p["alpha"])
    lo, hi = np.log(t_short) - _BELOW, np.log(t_long) + _ABOVE
    if kind == "springpot":
        s = np.sin(alpha * np.pi)
        c = float(p["c_alpha"])
        u, w = _edges(lo, hi)
        taus = np.exp(u)
        masses = w * s * np.exp(alpha * u) / (np.pi * c)
        instant = s * np.exp(alpha * lo) / (alpha * np.pi * c)
        fluidity = s * np.exp((alpha - 1.0) * hi) / (np.pi * c * (1.0 - alpha))
        return instant, taus, masses, fluidity
    # a fit's trial step may take k or tau_alpha to zero (a fluid fitted by a solid's
    # element): the smallest positive float, an enormous compliance the fit then leaves,
    # rather than a ZeroDivisionError
    tiny = np.finfo(float).tiny
    k, tau = max(float(p["k"]), tiny), max(float(p["tau_alpha"]), tiny)
    shift = np.log(tau)
    width = np.pi * (1.0 - alpha) / alpha  # the poles of L lie this far off the real axis
    u, w = _edges(lo - shift, hi - shift, 0.0, width)
    masses = w * _kv_spectrum(alpha, u) / k
    # the modes slower than the grid: a dashpot of their first-order term (under 1e-7 of
    # J over the window), its integral by the same quadrature
    top = hi - shift
    v, wv = _edges(top, max(top, 0.0) + 40.0, 0.0, width)
    fluidity = float(np.sum(wv * _kv_spectrum(alpha, v) * np.exp(-v))) / max(tau * k, tiny)
    return _kv_cumulative(alpha, lo - shift) / k, tau * np.exp(u), masses, fluidity


def mittag_leffler(alpha, x):
    """E_alpha(-x) for x >= 0 (array), 0 < alpha < 1, from the fractional KV element's
    spectrum (:func:`discrete_spectrum`; relative error of 1 - E under 2e-8 for
    0.1 <= alpha <= 0.95)."""
    x = np.asarray(x, dtype=float)
    r = x ** (1.0 / alpha)  # t / tau_alpha
    positive = r[r > 0]
    if not positive.size:
        return np.ones_like(x)
    instant, taus, masses, fluidity = discrete_spectrum(
        "kv", {"k": 1.0, "tau_alpha": 1.0, "alpha": alpha}, positive.min(), positive.max())
    return 1.0 - _sum(r, instant, taus, masses, fluidity)


def _sum(t, instant, taus, masses, fluidity):
    out = np.where(t > 0, instant, 0.0) + fluidity * t
    for start in range(0, t.size, 2048):  # blocks: a bounded temporary
        block = t[start:start + 2048]
        out[start:start + 2048] += (-np.expm1(-block[:, None] / taus[None, :])) @ masses
    return out


@dataclass(frozen=True, slots=True)
class FractionalModel:
    """A fractional creep model (lab/catalogue.SPECTRA), as the fits use it: the same
    fields as lab.creep.CreepModel (no chain parts, no derived times) and its
    compliance and response.

    terms : the springpot terms, ``"springpot"`` or ``"kv"`` (a fractional KV element);
    instant / flow : the names of the free spring's and dashpot's parameters, or None;
    bounds : ``{parameter: (lower, upper)}`` of the fit (the order alpha).
    """

    name: str
    description: str
    fitted: tuple
    terms: tuple
    instant: str | None = None
    flow: str | None = None
    derived: tuple = ()
    kv_pairs: tuple = ()
    parts: tuple = ()
    bounds: dict = field(default_factory=dict)

    @property
    def parameters(self):
        return self.fitted

    def _springpot(self, p):
        if self.name == "fractional-maxwell":  # c_alpha = k_inst tau_alpha^alpha
            return {"c_alpha": p["k_inst"] * p["tau_alpha"] ** p["alpha"], "alpha": p["alpha"]}
        return p

    def spectrum(self, p, t):
        """``(instant, taus, compliances, fluidity)`` of the model over the samples
        ``t`` [s] (:func:`discrete_spectrum`, the free spring and dashpot added; the
        modes faster than the grid as one mode far faster than the sampling)."""
        short, long = _window(t)
        instant, fluidity, taus, masses = 0.0, 0.0, [], []
        for term in self.terms:
            i, tau, m, f = discrete_spectrum(term, self._springpot(p) if term == "springpot"
                                             else p, short, long)
            # the modes faster than the grid: one mode far faster than the samples (full
            # at the first step, none at a load's first sample)
            fluidity += f
            taus.append(np.r_[short * np.exp(-_BELOW), tau])
            masses.append(np.r_[i, m])
        if self.instant:
            instant += 1.0 / p[self.instant]
        if self.flow:
            fluidity += 1.0 / p[self.flow]
        return instant, np.concatenate(taus), np.concatenate(masses), fluidity

    def compliance(self, p, t):
        """J(t) [m/N] at times t >= 0 [s] (J(0) = the free spring's compliance)."""
        t = np.asarray(t, dtype=float)
        if self.terms == ("springpot",):  # the closed form
            q = self._springpot(p)
            alpha = float(q["alpha"])
            j = t ** alpha / (q["c_alpha"] * gamma(1.0 + alpha))
            return j + (1.0 / p[self.instant] if self.instant else 0.0)
        instant, taus, masses, fluidity = self.spectrum(p, t)
        return instant + _sum(t, 0.0, taus, masses, fluidity)

    def response(self, p, t, force, step_load):
        """Displacement [m] under ``force`` [N] sampled at ``t`` [s]: a step at t = 0
        (F J(t)), or the sampled history superposed (first-order hold) over the
        discrete spectrum."""
        if step_load:
            return force * self.compliance(p, t)
        instant, taus, masses, fluidity = self.spectrum(p, t)
        t = np.asarray(t, dtype=float)
        force = np.asarray(force, dtype=float)
        return (instant * force + prony_history(t, force, taus, masses)
                + fluidity * cumulative_trapezoid(force, t, initial=0.0))


def _model(name, terms, instant=None, flow=None):
    spectrum = SPECTRA[name]
    specs = {**{p.name: p for e in ELEMENTS.values() for p in e.parameters},
             **SPECTRUM_PARAMETERS}
    return FractionalModel(name, spectrum.description,
                           tuple(specs[n] for n in spectrum.parameters), terms, instant, flow,
                           bounds={"alpha": ALPHA_BOUNDS})


#: the fractional models by name (lab/catalogue.SPECTRA)
FRACTIONAL_MODELS = {model.name: model for model in (
    _model("springpot", ("springpot",)),
    _model("fractional-kv", ("kv",)),
    _model("fractional-maxwell", ("springpot",), instant="k_inst"),
    _model("fractional-burgers", ("kv",), instant="k_inst", flow="b_flow"),
)}
