"""What a creep diagnosis says about one specimen, in words: what was found, what it
cannot be told from on this test's protocol, and what to measure next time. Built from
the diagnosis document alone (``effects``, ``ambiguous_with``,
``indistinguishable_with`` with its ``separate_by``), for the demo report, notebook 01
and fit-creep's output."""

__all__ = ["findings", "findings_line", "population_findings"]


def _names(effects):
    return " + ".join(effects) if effects else "no effect"


def findings(diagnosis):
    """{found, cannot_tell_from, measure_next} sentences of one specimen's diagnosis."""
    effects = list(diagnosis.get("effects") or [])
    if not diagnosis.get("structured"):
        found = "the Kelvin–Voigt fit leaves no structure: nothing is missing"
    elif effects == ["unexplained"]:
        found = ("a structured residual that no effect of the catalogue explains, alone or "
                 "in combination")
    else:
        found = _names(effects)
    twins = diagnosis.get("indistinguishable_with") or []
    ambiguous = list(diagnosis.get("ambiguous_with") or [])
    cannot = [f"{_names(t.get('effects') or [])} (the same curve on this test)" for t in twins]
    cannot += [f"{name} (fits about as well)" for name in ambiguous]
    measure = []
    for twin in twins:
        how = twin.get("separate_by")
        if how and how not in measure:
            measure.append(how)
    return {"found": found,
            "cannot_tell_from": "; ".join(cannot) if cannot else "nothing",
            "measure_next": "; ".join(measure) if measure else (
                "a longer test or a recovery phase would tell the ambiguous ones apart"
                if ambiguous else "nothing more is needed for this diagnosis")}


def findings_line(diagnosis):
    """The findings on one line."""
    f = findings(diagnosis)
    line = f"found: {f['found']}"
    if f["cannot_tell_from"] != "nothing":
        line += f"; cannot be told from: {f['cannot_tell_from']}; to tell: {f['measure_next']}"
    return line


def population_findings(diagnosis):
    """What a population's diagnosis says across specimens (the load levels), in one
    sentence; None when it says nothing beyond the specimens'."""
    across = diagnosis.get("load_levels")
    if across is not None:
        if across["effects"]:
            slope = across["added_parameters"]["dk_dF"]
            return (f"across the load levels ({', '.join(f'{f:.3g}' for f in across['loads_N'])}"
                    f" N) the stiffness changes with the load: nonlinear-stiffness, dk/dF = "
                    f"{slope['value']:.3g} ± {slope['stderr']:.2g} 1/m "
                    f"(p = {across['p_value']:.2g})")
        p = across.get("p_value")
        return ("across the load levels the stiffness does not change with the load"
                + (f" (p = {p:.2g})" if p is not None else ""))
    for twin in diagnosis.get("indistinguishable_with") or []:
        loads = twin.get("loads_N") or []
        at = f" (every specimen at {loads[0]:.3g} N)" if loads else ""
        return (f"{_names(twin['effects'])} cannot be tested on one load level{at}; to "
                f"test it: {twin['separate_by']}")
    return None
