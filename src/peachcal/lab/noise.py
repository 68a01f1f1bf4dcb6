r"""The noise of a fit's residual as real instruments make it (white, OU / AR(1),
AR(1) + white, proportional to the signal), chosen by likelihood, and a test of
structure that holds under each.

Why. The old test (runs + Ljung–Box on the residual itself) asks "is the residual
white?". Measured creep files are not white: the instrument's noise is correlated over
several samples, so every candidate, the right one included, fails that test and the
diagnosis answers ``unexplained``. The question that matters is "does the residual
hold more than the instrument's noise?", which needs a model of that noise.

The noise model. Ornstein–Uhlenbeck noise (continuous-time AR(1)) of marginal sd
sigma and correlation time tau: the correlation of two samples dt apart is
:math:`\rho = e^{-dt/\tau}`. On an even grid this is the AR(1) e_t = phi e_{t-1} + a_t
with phi = exp(-dt/tau); on log-spaced times (several decades, dt growing with t) it
is the same physics with a per-step rho_i, early samples strongly correlated and late
ones nearly independent, which no sample-order AR(1) can describe. ``phi`` is reported
as the lag-1 correlation at the median spacing (tau = -dt_median / ln phi). Repeated
time stamps (dt = 0) are taken as one smallest positive spacing apart, and rho is
capped at :data:`RHO_MAX`, so that the whitening stays finite.

Estimation. Gaussian likelihood conditional on the first sample, with sigma profiled
out: -2 ln L(tau) = m ln(S(tau)/m) + sum ln(1 - rho_i^2), m = n - 1,
S = sum (e_i - rho_i e_{i-1})^2 / (1 - rho_i^2). On an even grid its minimum is the
closed-form lag-1 least-squares estimate phi = sum e_i e_{i-1} / sum e_{i-1}^2 (no
search, fast on 100 000 points); on an uneven grid a log-spaced scan of tau followed
by a bounded refinement. White (rho = 0) is the boundary of the OU family, so the
likelihood-ratio test of "ar1" against "white" has the null distribution
0.5 chi2_0 + 0.5 chi2_1; the noise is called ``ar1`` when its p-value is under
:data:`NOISE_ALPHA`. A negative lag-1 correlation is not OU noise: it stays ``white``.

Structure test (``residual_structure``). Prewhitening u_0 = e_0,
u_i = (e_i - rho_i e_{i-1}) / sqrt(1 - rho_i^2) turns OU noise into independent
N(0, sigma^2) innovations whatever the spacing, so sample-order tests are valid on u
even for log-spaced times (on the raw residual they are not: there they only say
that the noise is correlated). On u: the runs test (about zero) and the Ljung–Box
test at lag :data:`LJUNG_BOX_LAG` with lag - 1 degrees of freedom (one parameter, phi,
was estimated from the series: Box & Pierce 1970), with a trend test and a test of the
largest innovation (a jump). When the noise is ``white`` the runs and Ljung–Box tests
of the raw residual decide. Every verdict is Bonferroni over the tests that decide it
(each at alpha / 2 on white noise, alpha / 4 on correlated noise), so that a clean
curve is called structured in at most alpha of cases; the tests at alpha each, as
before, called two to four times as many clean curves structured, and the diagnosis
then answered ``unexplained`` on them.

Why this separates noise from missing physics. A model misfit is a smooth curve s(t)
added to the noise. (i) When s is large against the noise, it drives the estimated
phi towards 1; prewhitening with that phi turns the white part of the residual into
an MA(1) with strongly negative lag-1 correlation and leaves (1 - phi) s + phi Δs,
smooth and autocorrelated: both fail the Ljung–Box test. (ii) When s is small, phi
stays near the noise's own; s survives prewhitening scaled by (1 - phi) and shows as
low-frequency structure (long runs, correlation at lags 2..10). Its detectability
against the innovations is |s|/sigma * sqrt((1 - phi)/(1 + phi)): correlated noise
honestly hides more (a third as much power at phi = 0.8), which is the information
the data hold, not a defect of the test. AR(1) noise itself has none of these
signatures once whitened.

The correlation time is bounded: tau <= :data:`AR1_TAU_SHARE` (1/10) of the test's
span, so phi <= exp(-dt_median / (span / 10)) (0.9967 on 300 s at 10 Hz; the cap
:data:`RHO_MAX` still applies). Why 1/10. Unbounded, a misfit smooth on the scale of
the test (a missed recovery plateau: 10 % of the response over the whole test) drives
tau to the whole test and phi to RHO_MAX (phi 0.999 on a 260-sample log-spaced
creep-recovery curve whose KV fit missed its plateau by 10 %), and the misfit is then
scored as noise. A noise
that decorrelates ten times over the test is still a slow instrument wander (tens of
seconds on a 300 s test, far above the 0.1-1 s of a sensor's filter), while a misfit
is one smooth curve over the whole span: with tau <= span/10 the innovations keep
(1 - phi) s + phi Δs of it, and the degree-6 trend test (features of about span/7 and
longer) sees what the noise cannot produce. Smaller bounds (a few % of the span)
start to cut into real correlated noise on short curves (on 100 samples, span/10 is
10 samples, phi <= 0.905).

The other models. (a) ``arma11``: OU plus an independent white part (a sensor's
electronic noise on top of a slow wander), ARMA(1,1) e_i - phi e_{i-1} = a_i + theta
a_{i-1} with theta = -s phi, 0 <= s < 1 (s = 0: AR(1) alone; s -> 1: white alone), phi
under the same bound; conditional-innovations likelihood with scipy.signal.lfilter
(O(n); statsmodels' exact ARIMA(1,0,1) gives the same phi and theta to 3e-4, a
twentieth of their sd, on 3000 samples, and takes about ten times longer). On even
grids only: on log-spaced times the AR part's per-step rho_i makes the ARMA form
time-varying (a Kalman filter, not done); there arma11 is not tried and such noise is
taken as OU (whose structure test may then call it structured). Without the white
part, the AR(1) alone whitens such noise into an MA(1) of negative lag-1 correlation,
case (i) above, and the residual was called structured. arma11 is fitted only where
the AR(1) innovations' lag-1 score statistic m r1^2 exceeds 3 (it must exceed 10.8 to
win), which spares the fit on most AR(1) noise. Its structure test whitens by the ARMA
filter and keeps the trend test (GLS trend under the ARMA noise, fitted in both
models), the guard against a misfit called noise: misfit + white noise looks like
arma11 with phi at its bound.
(b) ``proportional`` (sd_i = b |f_i|, f the fitted curve, floored at 1e-3 of its
largest value) and ``proportional-absolute`` (sd_i = a + b |f_i|, one shape parameter
c = b max|f| / a by a bounded 1-D search, the scale profiled): how rheometers and load
cells state their error. Independent samples of unequal sd: the standardized residual
e_i / sd_i is white, and the raw white tests on it decide (``test: standardized``);
on the raw residual even the true model fails them (the late samples' larger noise).
The weights come from the fitted curve and are held during the refit (weighted least
squares).

The choice (:func:`estimate_noise`). Every candidate's exact Gaussian likelihood
(:func:`noise_neg2ll`: the residual standardized, n ln(|u|^2 / n) plus the
log-determinant of its correlation or relative-variance matrix), BIC with its noise
parameters counted (:data:`NOISE_MODELS`). A model leaves white noise only with strong
evidence, each step a likelihood-ratio test at :data:`NOISE_ALPHA` = 0.001: ar1 against
white as before (so the figures on white and AR(1) data stay), arma11 against ar1 (1
df) and white (2 df), the proportional models against white (1 df; the two-parameter
one also against the one-parameter one). Of the models that pass, the least BIC is
chosen. On white noise each step passes in 0.1 % of cases: the false-alarm rate of
the choice stays under 0.5 % (tests/test_34_noise_models.py: 0 of 400). Curves too
short to test (fewer than :data:`MIN_SAMPLES`) get no verdict at all: ``structured``
None with the reason (:func:`too_short_reason`), and the fit keeps plain least
squares (fit._creep_report), since nothing says that a noise model holds on them.

Standard errors (``gls_minimize``, used by fit._creep_report). Least squares under
AR(1) noise keeps nearly unbiased values but its covariance, which assumes white
noise, is too small by about (1 + phi)/(1 - phi) in variance for the slow parameters
(9x at phi = 0.8). Generalised least squares by prewhitening (Prais–Winsten /
Cochrane–Orcutt) minimises |W r|^2, W the whitening above, from the least-squares
optimum; lmfit's covariance of the whitened problem, scaled by its reduced chi-square,
is then the GLS covariance, honest under the noise model. phi is re-estimated from
the GLS residual and the refit repeated once when it moved. The Gaussian likelihood
of the whitened problem also gives the information criteria (n ln(|W r|^2 / n) +
sum ln(1 - rho_i^2), one parameter more for phi), which for rho = 0 is the white
formula exactly. :func:`noise_minimize` is the same for every model (GLS by the
ARMA filter for arma11, WLS for the proportional models) and :func:`noise_neg2ll` the
likelihood under it.
"""

import lmfit
import numpy as np
from scipy.optimize import minimize, minimize_scalar
from scipy.signal import lfilter
from scipy.special import chdtrc, chdtri, ndtr

from peachcal.files import REASON_SUFFIX as _REASON_SUFFIX

__all__ = ["AR1_TAU_SHARE", "LJUNG_BOX_LAG", "MIN_SAMPLES", "NOISE_ALPHA", "NOISE_MODELS",
           "RHO_MAX", "STRUCTURE_ALPHA", "TREND_DEGREE", "ar1_log_det", "estimate_noise",
           "gls_minimize", "noise_log_det", "noise_minimize", "noise_neg2ll", "prewhiten",
           "residual_structure", "standardize", "structured_verdict", "too_short_reason",
           "trend_test"]

#: size of the structure verdict: the share of clean curves called structured, at most
#: (Bonferroni over the tests that decide). 0.005, so that the diagnosis's false alarms
#: on clean curves stay under 1 % (benchmarks/bench_diagnosis.py measures them)
STRUCTURE_ALPHA = 0.005
#: lag of the Ljung–Box test
LJUNG_BOX_LAG = 10
#: p-value (likelihood ratio, AR(1) against white) under which the noise is "ar1": strict,
#: so that white-noise fits keep their least-squares values (GLS on 1 in 1000 of them)
NOISE_ALPHA = 0.001
#: largest correlation of neighbouring samples the whitening uses
RHO_MAX = 0.999
#: degree of the smooth trend of :func:`trend_test`
TREND_DEGREE = 6
#: relative spread of the sampling intervals under which the grid counts as even
_EVEN = 1e-3
#: longest correlation time of the OU / AR(1) noise (and of the AR part of arma11), as a
#: share of the test's span t[-1] - t[0] (of n - 1 samples when t is None): 1/10, so that
#: the noise decorrelates ten times over the test and a misfit smooth on the scale of
#: the test (a missed plateau, a flow) cannot be called noise (module docstring)
AR1_TAU_SHARE = 0.1
#: the noise models, with the number of noise parameters each estimates (BIC)
NOISE_MODELS = {"white": 1, "ar1": 2, "arma11": 3, "proportional": 1,
                "proportional-absolute": 2}
#: least number of samples the structure test needs (3 Ljung–Box lags)
MIN_SAMPLES = 3 * LJUNG_BOX_LAG
#: floor of |signal| of the proportional model, as a share of its largest value (a sd
#: of zero where the signal is zero would give those samples infinite weight)
_PROPORTIONAL_FLOOR = 1e-3
#: largest share of the AR(1) part cancelled by the MA part of arma11 (theta = -s phi)
_ARMA_SHARE_MAX = 0.99
#: arma11 is fitted only when the AR(1) innovations' lag-1 score statistic exceeds this
#: (chi2(1) at p = 0.08, far below the 10.8 at which it can be chosen): a screen that
#: spares the fit on most AR(1) noise (the score and the likelihood ratio agree
#: asymptotically: a noise that arma11 wins by 10.8 scores far above 3)
_ARMA_SCREEN = 3.0


def _intervals(t, n):
    """Sampling intervals [s] (1 per sample when t is None), repeated stamps floored."""
    if t is None:
        return np.ones(n - 1), True
    dt = np.diff(np.asarray(t, dtype=float))
    positive = dt[dt > 0]
    floor = float(positive.min()) if positive.size else 1.0
    dt = np.maximum(dt, floor)
    median = float(np.median(dt))
    return dt, bool(np.ptp(dt) <= _EVEN * median)


def _tau_max(dt):
    """Longest correlation time the noise models admit: AR1_TAU_SHARE of the span."""
    return AR1_TAU_SHARE * float(np.sum(dt))


def _phi_max(dt):
    """Largest lag-1 correlation at the median spacing: that of the bounded tau."""
    return min(float(np.exp(-np.median(dt) / _tau_max(dt))), RHO_MAX)


def too_short_reason(n, lag=LJUNG_BOX_LAG):
    """Why the structure of an ``n``-sample residual is not tested (None: it is)."""
    need = 3 * lag
    if n >= need:
        return None
    return f"too short to test: {n} samples, the tests need at least {need}"


def _rho(dt, even, tau):
    if not tau > 0:
        return 0.0 if even else np.zeros_like(dt)
    if even:
        return min(float(np.exp(-np.median(dt) / tau)), RHO_MAX)
    return np.minimum(np.exp(-dt / tau), RHO_MAX)


def _coefficients(t, n, phi):
    """Per-step correlation rho_i (a scalar on an even grid) for lag-1 correlation phi
    at the median spacing."""
    dt, even = _intervals(t, n)
    phi = min(float(phi), RHO_MAX)
    if not phi > 0:
        return 0.0
    tau = -float(np.median(dt)) / np.log(phi)
    return _rho(dt, even, tau)


def _whiten(e, rho):
    """u_0 = e_0, u_i = (e_i - rho_i e_{i-1}) / sqrt(1 - rho_i^2), down the columns of a
    2-D e."""
    if np.isscalar(rho) and rho == 0:
        return e
    scale = 1.0 / np.sqrt(1.0 - np.square(rho))
    if e.ndim == 2 and not np.isscalar(rho):
        rho, scale = rho[:, None], scale[:, None]
    out = np.empty_like(e)
    out[0] = e[0]
    out[1:] = (e[1:] - rho * e[:-1]) * scale
    return out


def _neg2ll(e, rho):
    """-2 ln L conditional on e_0, sigma profiled out (constants dropped)."""
    m = e.size - 1
    one_minus = 1.0 - np.square(rho)
    innov = e[1:] - rho * e[:-1]
    s = float(np.sum(innov**2 / one_minus))
    log_det = m * np.log(one_minus) if np.isscalar(one_minus) else np.sum(np.log(one_minus))
    return m * np.log(max(s, np.finfo(float).tiny) / m) + float(log_det)


def prewhiten(residual, t=None, phi=0.0):
    """The innovations of ``residual`` under OU / AR(1) noise of lag-1 correlation
    ``phi`` at the median spacing of ``t`` (sample order when t is None): u_0 = e_0,
    u_i = (e_i - rho_i e_{i-1}) / sqrt(1 - rho_i^2), independent with the marginal
    variance when the noise model holds. ``phi`` <= 0 returns the residual."""
    e = np.asarray(residual, dtype=float)
    return _whiten(e, _coefficients(t, e.size, phi))


def ar1_log_det(t, n, phi):
    """ln det of the correlation matrix of n OU samples at t: sum ln(1 - rho_i^2)."""
    rho = _coefficients(t, n, phi)
    if np.isscalar(rho):
        return (n - 1) * float(np.log1p(-rho**2))
    return float(np.sum(np.log1p(-np.square(rho))))


def _fit_ou(e, dt, even):
    """Conditional maximum likelihood of the OU noise: (phi at the median spacing,
    tau or None, -2 ln L)."""
    median = float(np.median(dt))
    if even:
        den = float(e[:-1] @ e[:-1])
        phi = min(float(e[1:] @ e[:-1]) / den, _phi_max(dt)) if den > 0 else 0.0
        if not phi > 0:
            return 0.0, None, _neg2ll(e, 0.0)
        return phi, -median / np.log(phi), _neg2ll(e, phi)
    grid = np.geomspace(dt.min() / 10, max(_tau_max(dt), dt.min()), 41)
    values = np.array([_neg2ll(e, _rho(dt, False, tau)) for tau in grid])
    i = int(np.argmin(values))
    lo, hi = np.log(grid[max(i - 1, 0)]), np.log(grid[min(i + 1, grid.size - 1)])
    refined = minimize_scalar(lambda s: _neg2ll(e, _rho(dt, False, np.exp(s))),
                              bounds=(lo, hi), method="bounded", options={"xatol": 1e-3})
    tau, best = float(np.exp(refined.x)), float(refined.fun)
    if values[i] < best:
        tau, best = float(grid[i]), float(values[i])
    return min(float(np.exp(-median / tau)), RHO_MAX), tau, best


def _arma_scale2(phi, theta):
    """gamma_0 / sigma_a^2 of ARMA(1,1): marginal over innovation variance."""
    return (1.0 + 2.0 * phi * theta + theta**2) / (1.0 - phi**2)


def _arma_whiten(e, phi, theta):
    """u_0 = e_0, u_i = a_i sqrt(gamma_0 / sigma_a^2), a the conditional (a_0 = 0)
    innovations of ARMA(1,1) e_i - phi e_{i-1} = a_i + theta a_{i-1}, down the columns
    of a 2-D e: independent with the marginal variance when the model holds."""
    out = np.empty_like(e)
    out[0] = e[0]
    out[1:] = lfilter([1.0], [1.0, theta], e[1:] - phi * e[:-1], axis=0)
    out[1:] *= np.sqrt(_arma_scale2(phi, theta))
    return out


def _proportional_weights(signal, n, absolute_share=None):
    """Relative sd of each sample, rms 1: |signal| (floored) for ``proportional``,
    1 + c |signal| / max|signal| for ``proportional-absolute`` (c = absolute_share)."""
    g = np.abs(np.asarray(signal, dtype=float)) if signal is not None else np.ones(n)
    top = float(g.max()) if g.size and g.max() > 0 else 1.0
    if absolute_share is None:
        w = np.maximum(g, _PROPORTIONAL_FLOOR * top)
    else:
        w = 1.0 + absolute_share * g / top
    return w / np.sqrt(np.mean(w**2)), top


def _transform(noise, t, n, signal=None):
    """(u(e): the residual whitened or standardized under ``noise``, linear in e and
    down the columns of a 2-D e; ln det of the noise's correlation matrix, the rms of
    the standardization taken as 1)."""
    model = noise["model"]
    if model == "ar1":
        rho = _coefficients(t, n, noise["phi"])
        return (lambda e: _whiten(e, rho)), ar1_log_det(t, n, noise["phi"])
    if model == "arma11":
        phi, theta = noise["parameters"]["phi"], noise["parameters"]["theta"]
        return ((lambda e: _arma_whiten(e, phi, theta)),
                -(n - 1) * float(np.log(_arma_scale2(phi, theta))))
    if model in ("proportional", "proportional-absolute"):
        share = noise["parameters"].get("absolute_share")
        w, _ = _proportional_weights(signal, n, share)

        def standardized(e):
            return e / (w[:, None] if e.ndim == 2 else w)

        return standardized, 2.0 * float(np.sum(np.log(w)))
    return (lambda e: e), 0.0


def standardize(residual, noise, t=None, signal=None):
    """The residual whitened (ar1, arma11) or standardized (proportional models) under
    ``noise`` (a dict of :func:`estimate_noise`): independent with one variance when
    the noise model holds. ``signal``: the fitted curve the proportional sd follows."""
    e = np.asarray(residual, dtype=float)
    return _transform(noise, t, e.size, signal)[0](e)


def noise_log_det(noise, t, n, signal=None):
    """ln det of the correlation (or relative-variance) matrix of ``noise`` on n samples
    (:func:`ar1_log_det` for ar1; 0 for white)."""
    return _transform(noise, t, n, signal)[1]


def noise_neg2ll(residual, noise, t=None, signal=None):
    """-2 ln L of ``residual`` under ``noise`` (exact Gaussian, the scale profiled out,
    constants dropped as lmfit does): n ln(|u|^2 / n) + ln det, u :func:`standardize`."""
    e = np.asarray(residual, dtype=float)
    apply, log_det = _transform(noise, t, e.size, signal)
    u = apply(e)
    return e.size * float(np.log(max(float(u @ u), np.finfo(float).tiny) / e.size)) + log_det


def _fit_arma11(e, dt, start_phi):
    """AR(1) + white noise on an even grid, as ARMA(1,1) with theta = -s phi, 0 <= s <
    1 (theta = 0: AR(1) alone; theta -> -phi: white alone), phi bounded as the OU's:
    conditional-innovations (CSS) likelihood, profiled scale. Returns (phi, theta,
    -2 ln L by :func:`noise_neg2ll`)."""
    top = _phi_max(dt)

    n, first = e.size, float(e[0]) ** 2

    def cost(x):  # noise_neg2ll of arma11, inlined: the fit's inner loop
        phi, share = x
        theta = -share * phi
        a = lfilter([1.0], [1.0, theta], e[1:] - phi * e[:-1])
        scale2 = _arma_scale2(phi, theta)
        total = max(first + scale2 * float(a @ a), np.finfo(float).tiny)
        return n * np.log(total / n) - (n - 1) * np.log(scale2)

    bounds = [(0.0, top), (0.0, _ARMA_SHARE_MAX)]
    # one start, from the moments of AR(1) + white: r2 / r1 = phi, r1 = phi (1 - white
    # share); the white share w relates to theta = -s phi through the MA(1) part
    x = e - e.mean()
    c0 = float(x @ x)
    r1, r2 = (float(x[k:] @ x[:-k]) / c0 for k in (1, 2))
    phi0 = float(np.clip(r2 / r1 if r1 > 0 else start_phi, max(start_phi, 0.05), top))
    white = float(np.clip(1.0 - r1 / phi0, 0.0, 0.95))
    # gamma_1 / gamma_0 of the MA(1) part (1 - phi B) e: -phi w / ((1 - w)(1 - phi^2) +
    # (1 + phi^2) w), and theta / (1 + theta^2) equals it
    ratio = -phi0 * white / ((1 - white) * (1 - phi0**2) + (1 + phi0**2) * white)
    theta0 = (1 - np.sqrt(max(1 - 4 * ratio**2, 0.0))) / (2 * ratio) if ratio < 0 else 0.0
    share0 = float(np.clip(-theta0 / phi0, 0.0, 0.95))
    best = minimize(cost, (phi0, share0), method="L-BFGS-B", bounds=bounds)
    phi, share = (float(v) for v in best.x)
    return phi, -share * phi, float(best.fun)


def _ma_score(e, phi):
    """m r1^2 of the AR(1) innovations: the score statistic for an MA term beside the
    AR(1), about chi2(1) when the AR(1) is the noise."""
    u = e[1:] - phi * e[:-1]
    u = u - u.mean()
    den = float(u @ u)
    return u.size * (float(u[1:] @ u[:-1]) / den) ** 2 if den > 0 else 0.0


def _fit_absolute_share(e, signal):
    """proportional-absolute: sd_i = a (1 + c |f_i| / max|f|), c by profile likelihood
    over 1e-3..1e4 (c -> 0: white; c -> infinity: proportional). Returns (c, -2 ln L)."""
    def cost(log_c):
        return noise_neg2ll(e, {"model": "proportional-absolute",
                                "parameters": {"absolute_share": float(np.exp(log_c))}},
                            signal=signal)

    grid = np.linspace(np.log(1e-3), np.log(1e4), 29)
    values = np.array([cost(v) for v in grid])
    i = int(np.argmin(values))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, grid.size - 1)]
    refined = minimize_scalar(cost, bounds=(lo, hi), method="bounded",
                              options={"xatol": 1e-3})
    if refined.fun < values[i]:
        return float(np.exp(refined.x)), float(refined.fun)
    return float(np.exp(grid[i])), float(values[i])


def trend_test(residual, t=None, degree=TREND_DEGREE, noise=None):
    """Likelihood-ratio test, under the noise fitted in both models (OU / AR(1); the
    ``arma11`` one when ``noise`` is arma11), of a smooth trend in the residual
    (Legendre polynomials of degree 0..``degree`` in the sample index, i.e. in time on
    an even grid and in log time on a log-spaced one) against none. Returns the p-value
    (chi2 with degree + 1 degrees of freedom)."""
    e = np.asarray(residual, dtype=float)
    dt, even = _intervals(t, e.size)
    basis = np.polynomial.legendre.legvander(np.linspace(-1.0, 1.0, e.size), degree)
    if noise is not None and noise["model"] == "arma11":
        def fit(series, start):
            phi, theta, value = _fit_arma11(series, dt, start)
            return phi, {"model": "arma11",
                         "parameters": {"phi": phi, "theta": theta}}, value

        phi0 = noise["parameters"]["phi"]
        _, current, null = fit(e, phi0)
        alt = null
        for _ in range(3):
            apply, _ = _transform(current, t, e.size)
            # every row: the likelihood holds u_0 = e_0, which carries the level that
            # a near-unit-root filter takes out of the others
            a, y = apply(basis), apply(e)
            beta = np.linalg.solve(a.T @ a, a.T @ y)
            phi0, current, value = fit(e - basis @ beta, phi0)
            if value > alt - 1e-9 * abs(alt):
                alt = min(alt, value)
                break
            alt = value
        return float(chdtrc(degree + 1, max(null - alt, 0.0)))
    _, tau, null = _fit_ou(e, dt, even)
    alt = null
    for _ in range(3):  # GLS trend for the current noise, then the noise for the trend
        rho = _rho(dt, even, tau) if tau is not None else 0.0
        a, y = _whiten(basis, rho)[1:], _whiten(e, rho)[1:]
        beta = np.linalg.solve(a.T @ a, a.T @ y)  # Legendre columns: well conditioned
        _, tau, value = _fit_ou(e - basis @ beta, dt, even)
        if value > alt - 1e-9 * abs(alt):
            alt = min(alt, value)
            break
        alt = value
    return float(chdtrc(degree + 1, max(null - alt, 0.0)))


def _lr_threshold(df):
    """-2 ln L decrease a richer noise model needs: chi2 (df) at NOISE_ALPHA."""
    return float(chdtri(df, NOISE_ALPHA))


def estimate_noise(residual, t=None, alpha=NOISE_ALPHA, signal=None, models=None):
    """The noise model of ``residual`` sampled at ``t``, chosen by likelihood among
    :data:`NOISE_MODELS`.

    Parameters
    ----------
    residual : array
        data - fit [residual units, m for creep].
    t : array or None
        Sample times [s] (sample order when None).
    alpha : float
        Size of each step away from white noise (likelihood ratio): ``ar1`` when its
        test against white has p < alpha, as before; ``arma11`` when it beats ar1 (and
        white) at alpha; the proportional models when they beat white at alpha.
    signal : array or None
        The fitted curve [residual units]: the proportional models are tried only with
        it (their sd follows |signal|, the weights from the fitted curve).
    models : iterable of str or None
        The candidates (default: all that apply). arma11 is tried on even grids only.

    Returns
    -------
    dict
        ``model`` (the one chosen: of those that pass their likelihood-ratio step, the
        least BIC), ``phi`` (the OU / AR(1) lag-1 correlation at the median spacing,
        the estimate also when the model is not ar1), ``tau_s`` (its correlation time
        [s], samples when t is None; None when phi <= 0), ``sigma`` (the marginal sd
        under the chosen model: rms of the standardized residual [residual units]),
        ``p_value`` (the likelihood-ratio test of ar1 against white), ``even``,
        ``tau_max_s`` (the bound on tau, AR1_TAU_SHARE of the span), ``parameters``
        (the chosen model's: ar1 ``phi``, ``tau_s``; arma11 ``phi``, ``theta``,
        ``ar_sd``, ``white_sd``, ``white_share``; proportional ``relative_sd``;
        proportional-absolute ``absolute_sd``, ``relative_sd``, ``absolute_share``),
        ``bic`` (per candidate tried: -2 ln L + k ln n, k its noise parameters) and
        ``neg2ll`` (the same without the penalty).
    """
    e = np.asarray(residual, dtype=float)
    n = e.size
    dt, even = _intervals(t, n)
    wanted = set(NOISE_MODELS if models is None else models) | {"white"}
    white = _neg2ll(e, 0.0)
    phi, tau, best = _fit_ou(e, dt, even)
    lr = white - best
    p_value = float(0.5 * chdtrc(1, lr)) if lr > 0 else 1.0
    fitted = {"white": ({}, noise_neg2ll(e, {"model": "white"}))}
    passed = {"white"}
    if "ar1" in wanted and phi > 0:
        fitted["ar1"] = ({"phi": float(phi), "tau_s": None if tau is None else float(tau)},
                         noise_neg2ll(e, {"model": "ar1", "phi": phi}, t))
        if p_value < alpha:
            passed.add("ar1")
    if "arma11" in wanted and even and n >= MIN_SAMPLES and "ar1" in passed and \
            _ma_score(e, phi) > _ARMA_SCREEN:
        # only beside a correlated noise whose innovations are left correlated at lag 1
        # (the white part of AR(1) + white shows there): a cheap screen before the fit
        a_phi, theta, value = _fit_arma11(e, dt, phi)
        fitted["arma11"] = ({"phi": a_phi, "theta": theta}, value)
        if a_phi > 0 and \
                fitted["ar1"][1] - value > _lr_threshold(1) and \
                fitted["white"][1] - value > _lr_threshold(2):
            passed.add("arma11")
    if signal is not None and np.ptp(np.abs(np.asarray(signal, dtype=float))) > 0:
        if "proportional" in wanted:
            value = noise_neg2ll(e, {"model": "proportional", "parameters": {}}, t, signal)
            fitted["proportional"] = ({}, value)
            if fitted["white"][1] - value > _lr_threshold(1):
                passed.add("proportional")
        if "proportional-absolute" in wanted:
            share, value = _fit_absolute_share(e, signal)
            fitted["proportional-absolute"] = ({"absolute_share": share}, value)
            if fitted["white"][1] - value > _lr_threshold(1) and (
                    "proportional" not in fitted
                    or fitted["proportional"][1] - value > _lr_threshold(1)):
                passed.add("proportional-absolute")
    bic = {m: value + NOISE_MODELS[m] * np.log(n) for m, (_, value) in fitted.items()}
    model = min(passed, key=bic.get)
    chosen = {"model": model, "phi": float(phi), "parameters": dict(fitted[model][0])}
    u = standardize(e, chosen, t, signal)
    sigma = float(np.sqrt(np.mean(u**2)))
    parameters = chosen["parameters"]
    if model == "arma11":
        parameters.update(_arma_parts(parameters["phi"], parameters["theta"],
                                      np.mean(u[1:] ** 2) / _arma_scale2(
                                          parameters["phi"], parameters["theta"])))
    elif model in ("proportional", "proportional-absolute"):
        w, top = _proportional_weights(signal, n, parameters.get("absolute_share"))
        # sd_i = sigma w_i = a + b |f_i|
        if model == "proportional":
            parameters["relative_sd"] = float(sigma * w[np.argmax(np.abs(signal))] / top)
        else:
            share = parameters["absolute_share"]
            unit = sigma * w[0] / (1.0 + share * abs(float(np.asarray(signal)[0])) / top)
            parameters["absolute_sd"] = float(unit)
            parameters["relative_sd"] = float(unit * share / top)
    return {"model": model, "phi": float(phi), "tau_s": None if tau is None else float(tau),
            "sigma": sigma, "p_value": p_value, "even": even,
            "tau_max_s": _tau_max(dt), "parameters": parameters,
            "bic": {m: float(v) for m, v in bic.items()},
            "neg2ll": {m: float(value) for m, (_, value) in fitted.items()}}


def _arma_parts(phi, theta, innovation_var):
    """AR(1) + white of an ARMA(1,1) (theta in [-phi, 0]): the AR part's marginal sd,
    the white part's sd and the white share of the variance."""
    white_var = max(-theta * innovation_var / phi, 0.0) if phi > 0 else innovation_var
    drive = max(innovation_var * (1 + theta**2) - (1 + phi**2) * white_var, 0.0)
    ar_var = drive / (1 - phi**2)
    total = ar_var + white_var
    return {"ar_sd": float(np.sqrt(ar_var)), "white_sd": float(np.sqrt(white_var)),
            "white_share": float(white_var / total) if total > 0 else 0.0}


def _ljung_box(series, lag, ddof):
    """Ljung–Box p-value at ``lag`` with lag - ddof degrees of freedom (statsmodels'
    acorr_ljungbox, whose direct correlation is O(n^2): a second on 100 000 points;
    here ``lag`` dot products, O(n lag))."""
    n = series.size
    x = series - series.mean()
    c0 = float(x @ x)
    r = np.array([float(x[k:] @ x[:-k]) for k in range(1, lag + 1)]) / c0
    q = n * (n + 2) * float(np.sum(r**2 / (n - np.arange(1, lag + 1))))
    return float(chdtrc(lag - ddof, q))


def _runs_test(series):
    """Wald–Wolfowitz runs test about zero: statsmodels' runstest_1samp(series,
    cutoff=0.0), same statistic and p-value, without its bookkeeping."""
    up = series >= 0.0
    n = up.size
    n_pos = int(np.count_nonzero(up))
    n_neg = n - n_pos
    runs = 1 + int(np.count_nonzero(up[1:] != up[:-1]))
    if runs == 1:
        return float(2.0 / 2.0 ** (min(n, 1024) - 1))
    npn = n_pos * n_neg
    mean = 2.0 * npn / n + 1
    sd = np.sqrt(2.0 * npn * (2.0 * npn - n) / n**2 / (n - 1.0))
    z = runs - mean
    if n < 50:  # continuity correction (SAS), as statsmodels
        z = z - 0.5 if z > 0.5 else (z + 0.5 if z < 0.5 else 0.0)
    return float(2 * ndtr(-abs(z / sd)))


def structured_verdict(tests):
    """``{"structured": bool}`` of :func:`residual_structure`'s result, or, where the
    residual could not be tested, ``{"structured": None, "structured_reason": why}``:
    what a document or a diagnosis says of it."""
    if tests["structured"] is None:
        key = "structured" + _REASON_SUFFIX
        return {"structured": None, key: tests.get(key, "not tested")}
    return {"structured": bool(tests["structured"])}


def residual_structure(residual, t=None, *, alpha=STRUCTURE_ALPHA, lag=LJUNG_BOX_LAG,
                       noise=None, signal=None):
    """Does ``residual`` (sampled at ``t``; sample order when None) hold more than its
    noise? Returns

    - ``structured``: True when the model misses something; None when the residual is
      too short to test (fewer than 3 ``lag`` samples) or constant, with
      ``structured_reason`` saying so;
    - ``runs_p``, ``ljung_box_p``: the runs and Ljung–Box tests of the raw residual
      (whiteness: under correlated noise they only say that the noise is correlated);
    - ``noise``: the noise model of :func:`estimate_noise` (or the one given);
    - ``test``: ``"raw"`` (white noise: the raw tests decide), ``"standardized"``
      (proportional noise: the runs and Ljung–Box tests of the residual divided by its
      sd decide) or ``"prewhitened"`` (ar1, arma11: the four tests below decide);
    - ``whitened_runs_p``: runs test of the innovations' signs (of the standardized
      residual); ``whitened_ljung_box_p``: their Ljung–Box test, with as many degrees
      of freedom fewer as correlation parameters were estimated (1 ar1, 2 arma11);
      ``trend_p``: :func:`trend_test` under the noise; ``jump_p``: the largest
      innovation against the robust sd (None where they do not decide).

    ``structured`` is True when a deciding p-value is below ``alpha`` divided by the
    number of deciding tests (Bonferroni); under each noise model it is so in at most
    ``alpha`` of cases. ``signal``: the fitted curve, for the proportional models.
    """
    residual = np.asarray(residual, dtype=float)
    out = {"structured": None, "runs_p": None, "ljung_box_p": None, "noise": None,
           "test": None, "whitened_runs_p": None, "whitened_ljung_box_p": None,
           "trend_p": None, "jump_p": None}
    reason = too_short_reason(residual.size, lag)
    if reason is None and np.ptp(residual) == 0:
        reason = "constant residual: nothing to test"
    if reason is not None:
        out["structured" + _REASON_SUFFIX] = reason
        return out
    runs_p, lb_p = _runs_test(residual), _ljung_box(residual, lag, 0)
    noise = estimate_noise(residual, t, signal=signal) if noise is None else noise
    out.update(runs_p=runs_p, ljung_box_p=lb_p, noise=noise)
    model = noise["model"]
    if model == "white":
        # two tests, Bonferroni: each at alpha / 2
        out.update(structured=bool(min(runs_p, lb_p) < alpha / 2), test="raw")
        return out
    innovations = standardize(residual, noise, t, signal)
    if model in ("proportional", "proportional-absolute"):
        # independent samples of unequal sd: the white tests on the standardized residual
        w_runs, w_lb = _runs_test(innovations), _ljung_box(innovations, lag, 0)
        out.update(structured=bool(min(w_runs, w_lb) < alpha / 2), test="standardized",
                   whitened_runs_p=w_runs, whitened_ljung_box_p=w_lb)
        return out
    w_runs = _runs_test(innovations)
    w_lb = _ljung_box(innovations, lag, 2 if model == "arma11" else 1)
    trend_p = trend_test(residual, t, noise=noise)
    jump_p = _largest_innovation_test(innovations)
    # four tests, Bonferroni: each at alpha / 4, so that their joint size stays under alpha
    out.update(structured=bool(min(w_runs, w_lb, trend_p, jump_p) < alpha / 4),
               test="prewhitened", whitened_runs_p=w_runs, whitened_ljung_box_p=w_lb,
               trend_p=trend_p, jump_p=jump_p)
    return out


def _largest_innovation_test(innovations):
    """p-value of the largest innovation: under the noise model the n innovations are
    independent N(0, sigma^2), so P(max |u| / sigma > z) = 1 - (1 - 2 Phi(-z))^n, with
    sigma the robust sd (1.4826 MAD) so that the jump itself does not inflate it.

    Why. A jump the model lacks (an instantaneous spring fitted by a KV element, a
    load that landed between two samples) is one innovation many sigma large. It also
    dominates the variance that normalises the Ljung–Box correlations, which then see
    nothing (p = 1.0 on a 0.48 mm jump in 2 um noise), and its few samples barely move
    the runs test: this test is the one that sees it."""
    u = innovations - np.median(innovations)
    sigma = 1.4826 * float(np.median(np.abs(u)))
    if not sigma > 0:
        return 1.0
    one = 2 * ndtr(-float(np.max(np.abs(u))) / sigma)
    return float(-np.expm1(u.size * np.log1p(-one)))


def gls_minimize(raw_residual, params, t, phi, max_nfev=None):
    """Generalised least squares under OU / AR(1) noise of lag-1 correlation ``phi``:
    lmfit (leastsq) of the prewhitened ``raw_residual(params)`` (fit - data), from
    ``params`` (at most ``max_nfev`` evaluations). Its covariance, scaled by the reduced
    chi-square of the whitened residual, is the GLS covariance."""
    rho = None

    def whitened(p):
        nonlocal rho
        r = raw_residual(p)
        if rho is None:
            rho = _coefficients(t, r.size, phi)
        return _whiten(r, rho)

    return lmfit.minimize(whitened, params.copy(), method="leastsq", max_nfev=max_nfev)


def noise_minimize(raw_residual, params, noise, t=None, signal=None, max_nfev=None):
    """Least squares under ``noise`` (a dict of :func:`estimate_noise`): GLS
    (prewhitened, ar1 and arma11) or WLS (standardized by the sd that follows
    ``signal``, the fitted curve, held fixed: the proportional models) of
    ``raw_residual(params)`` (fit - data) with lmfit (leastsq), from ``params``. Its
    covariance, scaled by the reduced chi-square of the transformed residual, is honest
    under the noise model; white noise gives ordinary least squares."""
    apply = None

    def transformed(p):
        nonlocal apply
        r = raw_residual(p)
        if apply is None:
            apply = _transform(noise, t, r.size, signal)[0]
        return apply(r)

    return lmfit.minimize(transformed, params.copy(), method="leastsq", max_nfev=max_nfev)
