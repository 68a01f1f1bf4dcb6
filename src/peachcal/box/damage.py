"""Damage outputs of a box run, from the DEM's contact record (kernels.Damage): per
contact episode (a touch from its start, an impact or the start of the record, to the
loss of contact), per contact and per fruit: the peak normal force, the largest Hertz
pressure, the energy the contact's dashpots, sliding and clipping dissipated, the
impacts; and the bruise model, a regression on a fruit's impacts applied after the
run with its coefficients from the scene (none are built in).

A contact's energy and deformation are shared between its two bodies by their
compliances 1/kn (series springs, as box.run splits the overlaps); the wood's share
of a wall contact is the wood's. The Hertz pressure p0 = (6 F E*^2 / (pi^3 R*^2))^(1/3)
takes the fruit's modulus E = k h / A from the creep test (k the creep fit's spring,
h and A the specimen's height and cross-section), scaled per fruit by its kn, with
1/E* = (1 - nu^2)/E_a + (1 - nu^2)/E_b and the wood rigid (E of wood ~10 GPa against
~0.2 MPa), 1/R* = 1/R_a + 1/R_b (a wall: R* = R_a).
"""

import math

import numpy as np
import pandas as pd

from peachcal.dem import kernels
from peachcal.dem.run import contact_totals
from peachcal.errors import InputError

__all__ = ["WALL_NAMES", "bruise_volume", "compliance_share", "damage_tables", "fruit_moduli",
           "hertz_pressure"]

#: the box walls in builders.box_walls order
WALL_NAMES = ("bottom", "side x0", "side x1", "side y0", "side y1")


def fruit_moduli(params, table):
    """Young's modulus of each fruit [Pa]: E = k h / A of the creep fit's parameter k (the
    main Kelvin–Voigt spring of every creep model; the population's mean, or the one
    fit), the specimens' height h and cross-section A, times the fruit's kn over the
    box's mean kn (per-fruit materials). The series elements of the richer models
    (k_inst, kn2) are left out: E is the main spring's.

    Parameters
    ----------
    params : Params
        The typed params (its creep section: k [N/m] and the specimens' height and
        diameter [m]).
    table : FruitTable
        The box's fruits (box.build), with each fruit's kn [N/m].

    Returns
    -------
    ndarray
        E per fruit [Pa].

    Raises
    ------
    InputError
        The creep section, its k or the specimens' geometry is missing.
    """
    creep = params.creep
    if creep is None or "k" not in creep.parameters:
        raise InputError("the Hertz pressure needs the creep fit's k (fit-creep)",
                         key="creep.parameters.k")
    specimens = [e.specimen for e in creep.entries if e.specimen is not None
                 and e.specimen.height_m and e.specimen.diameter_m]
    if not specimens:
        raise InputError("the Hertz pressure needs the creep specimens' height_m and "
                         "diameter_m (their files' metadata)", key="creep.specimen")
    h = float(np.mean([s.height_m for s in specimens]))
    area = float(np.mean([math.pi * s.diameter_m**2 / 4 for s in specimens]))
    modulus = creep.parameters["k"].value * h / area
    return modulus * table.kn / np.mean(table.kn)


def hertz_pressure(force, e_star, r_star):
    r"""The largest pressure [Pa] of a Hertz contact under ``force`` [N].

    .. math:: p_0 = \left(\frac{6 F E^{*2}}{\pi^3 R^{*2}}\right)^{1/3}

    Parameters
    ----------
    force : array_like
        The normal force [N] (a negative one counts as 0).
    e_star : array_like
        The contact's effective modulus E* [Pa].
    r_star : array_like
        The contact's effective radius R* [m].

    Returns
    -------
    ndarray
        The peak pressure [Pa].
    """
    force = np.maximum(np.asarray(force, dtype=float), 0.0)
    return np.cbrt(6.0 * force * e_star**2 / (math.pi**3 * r_star**2))


def bruise_volume(model, energy, force):
    """Bruise volume [m^3] of impacts absorbing ``energy`` [J] at peak ``force`` [N] in
    one fruit, by the scene's bruise model (box.scene.BruiseModel), 0 below its
    threshold.

    Parameters
    ----------
    model : BruiseModel
        ``energy-linear`` (a [mm^3], b [mm^3/J], threshold_J [J]) or ``force-power``
        (c [mm^3], n, threshold_N [N]).
    energy : array_like
        The energy the fruit's share of each impact dissipated [J].
    force : array_like
        Each impact's peak force [N].

    Returns
    -------
    ndarray
        The bruise volume per impact [m^3].
    """
    energy, force = np.asarray(energy, float), np.asarray(force, float)
    if model.kind == "energy-linear":
        mm3 = np.where(energy > model.threshold_J,
                       np.maximum(model.a_mm3 + model.b_mm3_J * energy, 0.0), 0.0)
    else:
        mm3 = np.where(force > model.threshold_N,
                       model.c_mm3 * np.maximum(force, 0.0) ** model.n, 0.0)
    return mm3 * 1e-9


def compliance_share(k_self, k_other):
    """Share of a contact's overlap (and energy) taken by the body of stiffness k_self
    (series springs; a zero stiffness is rigid). The same rule with the flow
    viscosities splits the irrecoverable overlap (a zero c_flow does not flow).
    Elementwise on arrays.

    Parameters
    ----------
    k_self, k_other : array_like
        The two bodies' stiffnesses [N/m] (or flow viscosities [N s/m]).

    Returns
    -------
    ndarray
        k_other / (k_self + k_other) [1]; 1 where k_other is 0, 0 where k_self is.
    """
    k_self, k_other = np.asarray(k_self, float), np.asarray(k_other, float)
    with np.errstate(divide="ignore", invalid="ignore"):
        share = k_other / (k_self + k_other)
    return np.where(k_other == 0, 1.0, np.where(k_self == 0, 0.0, share))


def damage_tables(packed, episodes, table, config, params, model=None):
    """(episodes, contacts, fruits) frames of a run: ``packed`` the vibrated scene after
    the run, ``episodes`` its contact episodes (Simulation.episodes(open_too=True)),
    ``table`` the fruit table, ``model`` the bruise model (None: no bruise columns).
    Without the creep test's k and specimen geometry the pressures are NaN.

    Parameters
    ----------
    packed : PackedScene
        The vibrated scene after the run (its contact slots and dissipated energies).
    episodes : ndarray
        The contact episodes (kernels.EV_* columns, SI).
    table : FruitTable
        The box's fruits (diameters [m], kn [N/m]).
    config : BoxConfig
        The scene (Poisson's ratio, the box wall's kn [N/m]).
    params : Params
        The typed params (for :func:`fruit_moduli`).
    model : BruiseModel, optional
        The bruise model.

    Returns
    -------
    episodes : DataFrame
        Per contact episode: fruit_id, other, ``start_s``, ``end_s`` [s], impact,
        ``impact_speed_m_s`` [m/s], ``peak_force_N`` [N], ``max_pressure_Pa`` [Pa],
        ``dissipated_J`` [J], other_fruit_id (0: a wall).
    contacts : DataFrame
        Per contact touched: fruit_id, other, peak force [N], peak pressure [Pa],
        dissipated energy [J], impacts.
    fruits : DataFrame
        Per fruit: layer, row, col, peak force [N], peak pressure [Pa], its share of
        the dissipated energy [J], impacts, damage_index (energy over the box's mean)
        and, with ``model``, ``bruise_volume_mm3`` [mm^3] and bruised.
    """
    nu = config.poisson_ratio
    try:
        moduli = fruit_moduli(params, table)
    except InputError:
        moduli = np.full(len(table.layer), np.nan)  # no creep test: no pressure
    radius = np.asarray(table.diameter, float) / 2
    kn = np.asarray(table.kn, float)
    slot_a, slot_b, wall = packed.slot_a, packed.slot_b, packed.slot_wall.astype(bool)
    reduced = (1 - nu**2) / moduli

    def pair(slots):
        """E*, R* and each body's energy share for these slots."""
        a, b, w = slot_a[slots], slot_b[slots], wall[slots]
        bb = np.where(w, 0, b)
        e_star = 1.0 / np.where(w, reduced[a], reduced[a] + reduced[bb])
        r_star = np.where(w, radius[a], radius[a] * radius[bb] / (radius[a] + radius[bb]))
        share_a = compliance_share(kn[a], np.where(w, config.wall_kn, kn[bb]))
        return e_star, r_star, share_a

    def other(slots):
        """What each slot's fruit touches: another fruit, or the wall by name."""
        return [WALL_NAMES[b] if w and b < len(WALL_NAMES) else
                (f"wall {b}" if w else f"fruit {b + 1}")
                for b, w in zip(slot_b[slots], wall[slots], strict=True)]

    slots = episodes[:, kernels.EV_SLOT].astype(int)
    e_star, r_star, share_a = pair(slots)
    ep = pd.DataFrame({
        "fruit_id": slot_a[slots] + 1,
        "other": other(slots),
        "start_s": episodes[:, kernels.EV_START], "end_s": episodes[:, kernels.EV_END],
        "impact": episodes[:, kernels.EV_IMPACT] > 0,
        "impact_speed_m_s": episodes[:, kernels.EV_SPEED],
        "peak_force_N": episodes[:, kernels.EV_PEAK],
        "max_pressure_Pa": hertz_pressure(episodes[:, kernels.EV_PEAK], e_star, r_star),
        "dissipated_J": episodes[:, kernels.EV_ENERGY],
        "share_fruit": share_a,
        "other_fruit_id": np.where(wall[slots], 0, slot_b[slots] + 1),
    })

    slot_peak, slot_impacts = contact_totals(episodes, len(slot_a))
    touched = np.flatnonzero((slot_peak > 0) | (packed.dissipated != 0))
    e_c, r_c, share_c = pair(touched)
    contacts = pd.DataFrame({
        "fruit_id": slot_a[touched] + 1,
        "other": other(touched),
        "peak_force_N": slot_peak[touched],
        "max_pressure_Pa": hertz_pressure(slot_peak[touched], e_c, r_c),
        "dissipated_J": packed.dissipated[touched],
        "impacts": slot_impacts[touched],
    })

    n = len(table.layer)
    fruits = pd.DataFrame({"fruit_id": np.arange(1, n + 1), "layer": table.layer,
                           "row": table.row, "col": table.col})
    peak = np.zeros(n)
    pressure = np.zeros(n) if np.all(np.isfinite(moduli)) else np.full(n, np.nan)
    energy = np.zeros(n)
    impacts = np.zeros(n, dtype=int)
    bruise = np.zeros(n)
    for q, c in enumerate(touched):
        a, b, w = slot_a[c], slot_b[c], wall[c]
        row = contacts.iloc[q]
        for body, share in ((a, share_c[q]), (None if w else b, 1 - share_c[q])):
            if body is None:
                continue
            peak[body] = max(peak[body], row.peak_force_N)
            pressure[body] = np.fmax(pressure[body], row.max_pressure_Pa)
            energy[body] += share * row.dissipated_J
            impacts[body] += int(row.impacts)
    if model is not None and len(ep):
        hits = ep[ep.impact]
        for body_col, share in (("fruit_id", hits.share_fruit),
                                ("other_fruit_id", 1 - hits.share_fruit)):
            volume = bruise_volume(model, share * hits.dissipated_J, hits.peak_force_N)
            np.add.at(bruise, hits[body_col].to_numpy() - 1, np.where(
                hits[body_col].to_numpy() > 0, volume, 0.0))
    fruits["peak_force_N"] = peak
    fruits["max_pressure_Pa"] = pressure
    fruits["dissipated_J"] = energy
    fruits["impacts"] = impacts
    mean = float(np.mean(energy))
    fruits["damage_index"] = energy / mean if mean > 0 else np.zeros(n)
    if model is not None:
        fruits["bruise_volume_mm3"] = bruise * 1e9
        fruits["bruised"] = fruits.bruise_volume_mm3 > model.significant_bruise_mm3
    return ep.drop(columns=["share_fruit"]), contacts, fruits
