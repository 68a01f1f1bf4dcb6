"""The flow dashpot that close-loop adds: its viscosity from the creep specimens in
which viscous-flow was diagnosed, a params document with it, and its least-squares
fit on the box measurement.

The loads in the box are set by the fruits' weight, so the flow is F·t/c_flow and the
observable is linear in the flow rate 1/c_flow: one probe run gives the response and
a one-parameter least-squares fit on the calibration durations gives c_flow and its
standard error.
"""

import copy
import math

import numpy as np

from peachcal.box.trace import residual_table
from peachcal.errors import InputError
from peachcal.params import as_params

__all__ = ["creep_flow_viscosity", "fit_scale", "specimen_to_contact", "with_flow"]


def specimen_to_contact(params):
    """The calibration's factor from a creep specimen's element to a DEM contact input
    (DEM kn / creep k), or None without both."""
    p = as_params(params)
    if p.dem is None or p.creep is None or "k" not in p.creep.parameters:
        return None
    return p.dem.kn.value / p.creep.parameters["k"].value


def creep_flow_viscosity(params):
    """(c_flow [N s/m] as a DEM contact input, note) from the creep specimens in which
    viscous-flow was named, or (None, why not).

    The DEM calibration maps a specimen's elements onto contact inputs by one factor
    (two contacts in series: kn = 2 k, cn = 2 b); the same factor maps b_flow. Several
    flowing specimens combine by their mean flow rate (harmonic mean of b_flow)."""
    factor = specimen_to_contact(params)
    if factor is None:
        return None, "no creep k and DEM kn to map the creep fit onto the contact"
    creep = as_params(params).creep
    specimens = creep.entries
    n = len(specimens)
    if "b_flow" in creep.parameters:
        # the population was fitted with the Burgers model
        b_flow = float(creep.parameters["b_flow"].value)
        source = "the population fit"
    else:
        flows, names = [], []
        for spec in specimens:
            added = (spec.diagnosis.get("added_parameters") or {}).get("b_flow")
            if "viscous-flow" in (spec.diagnosis.get("effects") or []) and added:
                flows.append(float(added["value"]))
                names.append(str(spec.sample_id))
        if not flows:
            return None, "no creep specimen shows viscous flow"
        b_flow = len(flows) / sum(1 / f for f in flows)
        source = (f"{', '.join(names)} ({len(flows)} of {n} specimens show flow: every "
                  "fruit of the box is given it)")
    note = f"b_flow = {b_flow:.4g} N s/m from {source}, times {factor:.4g} (DEM kn / creep k)"
    return b_flow * factor, note


def with_flow(params, c_flow, source):
    """A copy of the params document with a flow dashpot c_flow [N s/m] on the contact."""
    variant = copy.deepcopy(params)
    variant.setdefault("dem", {})["c_flow"] = {"value": float(c_flow), "stderr": None,
                                               "unit": "N s/m", "source": source}
    return variant


def fit_scale(before, probe, kind, measured, durations):
    """Least-squares s in observable ≈ before + s·(probe - before) on the calibration
    durations, with its stderr (n - 1 degrees of freedom)."""
    b = residual_table(kind, measured, before)
    p = residual_table(kind, measured, probe)
    keys = ["duration_s", "pct"] + (["layer", "position"] if kind == "per-fruit" else [])
    m = b.merge(p[[*keys, "predicted_mm"]], on=keys, suffixes=("_before", "_probe"))
    m = m[m.duration_s.isin(durations)]
    delta = (m.predicted_mm_probe - m.predicted_mm_before).to_numpy()
    target = (m.measured_mm - m.predicted_mm_before).to_numpy()
    sxx = float(delta @ delta)
    if sxx <= 0:
        raise InputError("the probe flow changed nothing at the calibration durations")
    s = float(delta @ target) / sxx
    rss = float(np.sum((target - s * delta) ** 2))
    se = math.sqrt(rss / (len(delta) - 1) / sxx) if len(delta) > 1 else None
    return s, se, len(delta)


# --------------------------------------------------------------------------- errors
