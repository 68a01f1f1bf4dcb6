"""Materials -> contact coefficients, and the time step, in plain Python.

Combination rules follow YADE 2023.02a (``Ip2_ViscElMat_ViscElMat_ViscElPhys``),
checked by printing its interactions: each coefficient of the two materials is
combined in series, 1/(1/a + 1/b), where a zero entry counts as rigid and is
skipped (so a wall with cn = 0 gives the contact the fruit's cn); friction is
tan(min of the two friction angles), i.e. the smaller coefficient. The series
elements peachcal adds beyond YADE (an instantaneous spring, a second KV element,
a flow dashpot; all zero = absent by default) combine by the same rule.
"""

import math
from dataclasses import dataclass, fields

__all__ = ["LAW_FIELDS", "SERIES_FIELDS", "ContactLaw", "Material", "auto_dt", "combine",
           "series", "stability_dt"]

#: the contact law's coefficients, once: the fields of :class:`Material` (with density)
#: and :class:`ContactLaw`, the columns of the kernels' law table in this order
#: (kernels.layout), the rule that combines two materials (:func:`combine`: each in
#: series, mu the smaller) and the DEM inputs of params.yaml's dem section (params.py).
#: A new term of the law is a field here, in both records, and its physics in
#: kernels/law.py
LAW_FIELDS = ("kn", "cn", "ks", "cs", "mu", "k_inst", "kn2", "cn2", "c_flow")
#: the series elements of the normal chain beyond YADE's (0 = absent)
SERIES_FIELDS = ("k_inst", "kn2", "cn2", "c_flow")


@dataclass(frozen=True, slots=True)
class Material:
    """A DEM material in SI. kn, ks [N/m]; cn, cs [N s/m]; mu [-]; density [kg/m^3].

    Beyond YADE's ViscElMat, optional series elements (0 = absent): ``k_inst`` [N/m]
    an instantaneous spring, ``kn2``/``cn2`` a second Kelvin–Voigt element,
    ``c_flow`` [N s/m] a free dashpot (viscous flow, irrecoverable).
    """

    kn: float
    cn: float = 0.0
    ks: float = 0.0
    cs: float = 0.0
    mu: float = 0.0
    density: float = 1000.0
    k_inst: float = 0.0
    kn2: float = 0.0
    cn2: float = 0.0
    c_flow: float = 0.0

    def __post_init__(self):
        for f in fields(self):
            value = getattr(self, f.name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"material {f.name} must be finite and >= 0, got {value!r}")


@dataclass(frozen=True, slots=True)
class ContactLaw:
    """Combined coefficients of one contact (same names as :class:`Material`)."""

    kn: float
    cn: float
    ks: float
    cs: float
    mu: float
    k_inst: float = 0.0
    kn2: float = 0.0
    cn2: float = 0.0
    c_flow: float = 0.0

    @property
    def is_plain_kv(self):
        return all(getattr(self, name) == 0 for name in SERIES_FIELDS)


def series(a, b):
    """Series combination with a zero entry skipped (treated as rigid).

    Parameters
    ----------
    a, b : float
        Two coefficients of one kind (stiffnesses [N/m] or viscosities [N s/m]).

    Returns
    -------
    float
        a b / (a + b); the other one where one is zero.
    """
    if a == 0:
        return b
    if b == 0:
        return a
    return a * b / (a + b)


def combine(m1, m2):
    """The contact law between two materials (YADE's rules).

    Parameters
    ----------
    m1, m2 : Material
        The materials of the two bodies (SI).

    Returns
    -------
    ContactLaw
        Each coefficient of :data:`LAW_FIELDS` in series (:func:`series`), mu the smaller.
    """
    values = {name: series(getattr(m1, name), getattr(m2, name))
              for name in LAW_FIELDS if name != "mu"}
    # tan(min(atan mu1, atan mu2)) == min(mu1, mu2)
    return ContactLaw(mu=min(m1.mu, m2.mu), **values)


#: steps per period of an under-damped contact oscillation
STEPS_PER_OSCILLATION = 200
#: steps per period of a prescribed wall excitation
STEPS_PER_EXCITATION = 32
#: largest dt as a share of the shortest retardation time of an over-damped contact;
#: the creep error of the scheme is about 0.18 * dt / t_rel of F/K (docs/dem.md)
RETARDATION_SHARE = 0.002


def stability_dt(law, m_eff):
    """Stability limit on dt [s] of the explicit springs of one contact of effective mass
    ``m_eff`` [kg] (a :class:`ContactLaw`, SI).

    For a spring k integrated explicitly beside a dashpot c treated implicitly, on a
    mass m, the step is stable while dt < c/k + sqrt((c/k)^2 + 4 m/k) (docs/dem.md
    §2): 2 sqrt(m/k) without damping, about 2 c/k (twice the retardation time) when
    over-damped. The series elements are implicit and set no limit.
    """
    limit = math.inf
    for k, c, m in ((law.kn, law.cn, m_eff), (law.ks, law.cs, m_eff * 2.0 / 7.0)):
        if k > 0:
            limit = min(limit, c / k + math.sqrt((c / k) ** 2 + 4 * m / k))
    return limit


def contact_dt(law, m_eff):
    """Accuracy limit on dt [s] for one contact of effective mass ``m_eff`` [kg].

    Under-damped (zeta < 1) springs: resolve the damped period. Over-damped ones:
    resolve the retardation time C/K. The implicit dashpot removes the explicit
    limit 2 m/C, so neither limit is a stability limit.
    """
    limits = [math.inf]
    for k, c, m in ((law.kn, law.cn, m_eff), (law.ks, law.cs, m_eff * 2.0 / 7.0)):
        if k <= 0:
            continue
        omega = math.sqrt(k / m)
        zeta = c / (2.0 * math.sqrt(k * m))
        if zeta < 1.0:
            limits.append(2 * math.pi / (omega * math.sqrt(1 - zeta**2)) / STEPS_PER_OSCILLATION)
        else:
            limits.append(RETARDATION_SHARE * c / k)
    if law.kn2 > 0 and law.cn2 > 0:
        limits.append(RETARDATION_SHARE * law.cn2 / law.kn2)
    return min(limits)


#: a sphere released at rest may fall this share of its radius in one step
FREE_FALL_SHARE = 1e-3


def auto_dt(laws_and_masses, excitation_periods=(), gravity=0.0, radius=math.inf,
            floor=1e-7):
    """The automatic time step.

    Parameters
    ----------
    laws_and_masses : iterable of (ContactLaw, float)
        The contacts that can occur and their effective masses [kg].
    excitation_periods : iterable of float
        Periods of the prescribed wall motions [s] (``STEPS_PER_EXCITATION`` steps each).
    gravity : float
        The magnitude of gravity [m/s^2].
    radius : float
        The smallest sphere's radius [m] (free fall of ``FREE_FALL_SHARE`` of it).
    floor : float
        The smallest step returned [s].

    Returns
    -------
    float
        The step [s]: the smallest accuracy limit (:func:`contact_dt`), half the
        stability limit, the excitations' and the free fall's.
    """
    dt = math.inf
    if gravity > 0 and math.isfinite(radius):
        dt = math.sqrt(2 * FREE_FALL_SHARE * radius / gravity)
    for law, m_eff in laws_and_masses:
        dt = min(dt, contact_dt(law, m_eff), 0.5 * stability_dt(law, m_eff))
    for period in excitation_periods:
        dt = min(dt, period / STEPS_PER_EXCITATION)
    if not math.isfinite(dt):
        dt = 1e-3
    return max(dt, floor)
