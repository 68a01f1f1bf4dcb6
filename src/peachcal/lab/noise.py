r"""The noise of a fit's residual: white or correlated, and a test of structure that
holds under either.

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
signatures once whitened. Limitation: noise that is OU *plus* an independent white
part (an ARMA(1,1)) looks like case (i) and is called structured; such files need an
ARMA noise model (statsmodels' ARIMA), not done here.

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
formula exactly.
"""

import lmfit
import numpy as np
from scipy.optimize import minimize_scalar
from scipy.special import chdtrc, ndtr

__all__ = ["LJUNG_BOX_LAG", "NOISE_ALPHA", "RHO_MAX", "STRUCTURE_ALPHA", "TREND_DEGREE",
           "ar1_log_det", "estimate_noise", "gls_minimize", "prewhiten", "residual_structure",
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
        phi = min(float(e[1:] @ e[:-1]) / den, RHO_MAX) if den > 0 else 0.0
        if not phi > 0:
            return 0.0, None, _neg2ll(e, 0.0)
        return phi, -median / np.log(phi), _neg2ll(e, phi)
    grid = np.geomspace(dt.min() / 10, max(dt.sum(), dt.min()), 41)
    values = np.array([_neg2ll(e, _rho(dt, False, tau)) for tau in grid])
    i = int(np.argmin(values))
    lo, hi = np.log(grid[max(i - 1, 0)]), np.log(grid[min(i + 1, grid.size - 1)])
    refined = minimize_scalar(lambda s: _neg2ll(e, _rho(dt, False, np.exp(s))),
                              bounds=(lo, hi), method="bounded", options={"xatol": 1e-3})
    tau, best = float(np.exp(refined.x)), float(refined.fun)
    if values[i] < best:
        tau, best = float(grid[i]), float(values[i])
    return min(float(np.exp(-median / tau)), RHO_MAX), tau, best


def trend_test(residual, t=None, degree=TREND_DEGREE):
    """Likelihood-ratio test, under OU noise fitted in both models, of a smooth trend
    in the residual (Legendre polynomials of degree 0..``degree`` in the sample index,
    i.e. in time on an even grid and in log time on a log-spaced one) against none.
    Returns the p-value (chi2 with degree + 1 degrees of freedom)."""
    e = np.asarray(residual, dtype=float)
    dt, even = _intervals(t, e.size)
    _, tau, null = _fit_ou(e, dt, even)
    basis = np.polynomial.legendre.legvander(np.linspace(-1.0, 1.0, e.size), degree)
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


def estimate_noise(residual, t=None, alpha=NOISE_ALPHA):
    """White or OU / AR(1) noise model of ``residual`` sampled at ``t``.

    Returns ``{"model": "white" | "ar1", "phi", "tau_s", "sigma", "p_value",
    "even"}``: phi the lag-1 correlation at the median spacing (the estimate, also when
    the model is white), tau_s the correlation time [s] (samples when t is None; None
    when phi <= 0), sigma the marginal sd [residual units] under the chosen model,
    p_value the likelihood-ratio test of ar1 against white, even whether the grid is.
    """
    e = np.asarray(residual, dtype=float)
    dt, even = _intervals(t, e.size)
    white = _neg2ll(e, 0.0)
    phi, tau, best = _fit_ou(e, dt, even)
    lr = white - best
    p_value = float(0.5 * chdtrc(1, lr)) if lr > 0 else 1.0
    model = "ar1" if phi > 0 and p_value < alpha else "white"
    u = prewhiten(e, t, phi) if model == "ar1" else e
    return {"model": model, "phi": float(phi), "tau_s": None if tau is None else float(tau),
            "sigma": float(np.sqrt(np.mean(u**2))), "p_value": p_value, "even": even}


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


def residual_structure(residual, t=None, *, alpha=STRUCTURE_ALPHA, lag=LJUNG_BOX_LAG,
                       noise=None):
    """Does ``residual`` (sampled at ``t``; sample order when None) hold more than its
    noise? Returns

    - ``structured``: True when the model misses something (None: too short to say);
    - ``runs_p``, ``ljung_box_p``: the runs and Ljung–Box tests of the raw residual
      (whiteness: under correlated noise they only say that the noise is correlated);
    - ``noise``: the noise model of :func:`estimate_noise` (or the one given);
    - ``test``: ``"raw"`` (white noise: the raw tests decide) or
      ``"prewhitened"`` (OU / AR(1) noise: the four tests below decide, Bonferroni);
    - ``whitened_runs_p``: runs test of the innovations' signs; ``whitened_ljung_box_p``:
      Ljung–Box of the innovations, lag - 1 degrees of freedom; ``trend_p``:
      :func:`trend_test`; ``jump_p``: the largest innovation against the robust sd
      (all None when the noise is white).

    ``structured`` is True when a deciding p-value is below ``alpha`` divided by the
    number of deciding tests (Bonferroni); on white noise and on OU / AR(1) noise it is
    so in at most ``alpha`` of cases.
    """
    residual = np.asarray(residual, dtype=float)
    out = {"structured": None, "runs_p": None, "ljung_box_p": None, "noise": None,
           "test": None, "whitened_runs_p": None, "whitened_ljung_box_p": None,
           "trend_p": None, "jump_p": None}
    if residual.size < 3 * lag or np.ptp(residual) == 0:
        return out
    runs_p, lb_p = _runs_test(residual), _ljung_box(residual, lag, 0)
    noise = estimate_noise(residual, t) if noise is None else noise
    out.update(runs_p=runs_p, ljung_box_p=lb_p, noise=noise)
    if noise["model"] == "white":
        # two tests, Bonferroni: each at alpha / 2
        out.update(structured=bool(min(runs_p, lb_p) < alpha / 2), test="raw")
        return out
    innovations = prewhiten(residual, t, noise["phi"])
    w_runs, w_lb = _runs_test(innovations), _ljung_box(innovations, lag, 1)
    trend_p = trend_test(residual, t)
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
