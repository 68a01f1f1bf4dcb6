"""Convert public measured creep, creep-recovery and relaxation curves into peachcal's
CSV formats (docs/formats.md), written to data/real/.

    python tools/convert_real_data.py --pyrheo DIR --reptate DIR --wood DIR

Each DIR is a clone of the source repository (a work tree or a bare git directory; a
bare one is read at the commit named in SOURCES with ``git show``). The raw source
files are not kept in this repository: only the converted curves, with their
provenance in each file's metadata and in data/real/README.md. The wood spreadsheets
are read with openpyxl (needed by this script only, not by peachcal).

Conversions (every one is exact: only units and a nominal geometry change):

- shear creep compliance J(t) [1/Pa] (pyRheo, RepTate): a nominal plate, gap
  ``PLATE_GAP_M`` and diameter ``PLATE_DIAMETER_M`` (area A), under a step stress
  sigma0 (the source's where it states one, else a round number chosen so that the
  last strain is of order 0.1): strain = sigma0 J(t), force F = sigma0 A. peachcal's
  k, b map back to shear moduli and viscosities by the geometry factor, G = k h/A and
  eta = b h/A (the fit's ``moduli``), e.g. the flow viscosity eta0 = b_flow h/A.
- recovered strain gamma_r(t) after unloading (RepTate CM3 recovery): written as the
  step response of sigma0, strain = gamma_r(t). By superposition, after a creep long
  enough to reach steady flow, gamma_r(t) = sigma0 (J(t) - t/eta0): the recoverable
  compliance, which has no flow and plateaus at the steady-state compliance Je0.
- tensile creep strain of wood strips (Ferrara & Wittel): the source's creep strain
  (the elastic strain at loading removed, starting at 0) against time [h -> s], the
  source's creep load [N] as the step, the real cross-section as an equivalent
  cylinder diameter sqrt(4 A / pi) and a nominal gauge height ``WOOD_HEIGHT_M``.
- relaxation modulus G(t) [Pa] (pyRheo): a nominal plate under a step strain
  ``RELAXATION_STRAIN``: displacement d0 = strain h, force F(t) = G(t) strain A.
"""

import argparse
import math
import subprocess
from pathlib import Path

import numpy as np

OUT = Path(__file__).resolve().parents[1] / "data" / "real"

PLATE_GAP_M = 1.0e-3
PLATE_DIAMETER_M = 25.0e-3
PLATE_AREA_M2 = math.pi * PLATE_DIAMETER_M**2 / 4
WOOD_HEIGHT_M = 10.0e-3
RELAXATION_STRAIN = 0.01

PYRHEO = ("https://github.com/comphy-lab/pyRheo", "9435084aa64c3a59039137227f48127bee384f36",
          "GPL-3.0")
REPTATE = ("https://github.com/jorge-ramirez-upm/RepTate",
           "4aeb671fa8a118c39c83c6df7d07a2d09fa29c30", "GPL-3.0")
WOOD = ("https://github.com/alessiafe/Mesoscale-Creep-Evaluation-Routines",
        "0863aafdba82529c45f3b8d6862a1a98a82ad75d", "MIT (the repository's LICENSE; the "
        "dataset is also published as Mendeley Data 10.17632/vmvpvjj4g3.2)")

#: file stem -> (source, path in the source, sigma0 [Pa], material, temperature [C],
#: what to expect, the source's number (quantity, value) or None, the source's fit)
PYRHEO_CREEP = {
    "pyrheo_ps130_creep": ("demos/data/polystyrene/creep_ps130_data.csv", 100.0,
                           "polystyrene melt (shear creep)", 130,
                           "flow", None, "none published for this temperature; 130 C is "
                           "near Tg: the 8 h test may end before terminal flow"),
    "pyrheo_ps145_creep": ("demos/data/polystyrene/creep_ps145_data.csv", 10.0,
                           "polystyrene melt (shear creep)", 145, "flow", None,
                           "none published for this temperature; terminal flow expected"),
    "pyrheo_ps160_creep": ("demos/data/polystyrene/creep_ps160_data.csv", 10.0,
                           "polystyrene melt (shear creep)", 160, "flow", None,
                           "none published for this temperature; terminal flow expected"),
    "pyrheo_ps175_creep": ("demos/data/polystyrene/creep_ps175_data.csv", 10.0,
                           "polystyrene melt (shear creep)", 175, "flow",
                           ("eta0_Pa_s", 268205.48),
                           "pyRheo demos/bayesian_optimization/demo_moo_fitting_creep.ipynb: "
                           "fractional Maxwell liquid, G = 40929 Pa s^beta, "
                           "eta_s = 268205 Pa s, beta = 0.36 (its BO notebook "
                           "demo_bo_fitting_creep_polystyrene190.ipynb on the same file: "
                           "eta = 274202 Pa s)"),
    "pyrheo_ps190_creep": ("demos/data/polystyrene/creep_ps190_data.csv", 1.0,
                           "polystyrene melt (shear creep)", 190, "flow",
                           ("eta0_Pa_s", 68281.07521005868),
                           "pyRheo demos/demo_creep_polystyrene.ipynb: fractional Maxwell "
                           "liquid, G = 25857 Pa s^beta, eta_s = 68281 Pa s, beta = 0.422"),
    "pyrheo_mucus_creep": ("demos/data/mucus/creep_mucus_data.csv", 0.1, "mucus (shear creep)",
                           None, "too-short", None,
                           "pyRheo demos/demo_creep_mucus.ipynb: fractional Kelvin-Voigt "
                           "(spring-pot and dashpot), G = 0.559, eta_p = 0.311, "
                           "beta = 0.106; 20 samples over 10 s"),
    "pyrheo_perihepatic_creep": ("demos/data/perihepatic_abscess/creep_perihepatic_data.csv",
                                 0.01, "perihepatic abscess tissue (shear creep)", None,
                                 "any", None,
                                 "pyRheo demos/demo_creep_perihepatic.ipynb: auto -> "
                                 "fractional Kelvin-Voigt, G = 0.116, V = 0.480, "
                                 "alpha = 0.980, beta = 0.0069 (compliance still rising "
                                 "at the end: no plateau, no terminal slope stated)"),
}

#: file stem -> (path, material, the source's fit[, the source's equilibrium modulus [Pa]])
PYRHEO_RELAXATION = {
    "pyrheo_fishmuscle_relaxation": ("demos/data/fish_muscle/stressrelaxation_fishmuscle_data"
                                     ".csv", "fish muscle (food tissue)",
                                     "pyRheo demos/demo_relaxation_fishmuscle.ipynb: fractional "
                                     "Maxwell, G = 22074, V = 869958, alpha = 0.674, "
                                     "beta = 0.110"),
    "pyrheo_hdpe_relaxation": ("demos/data/polyethylene/stressrelaxation_hdpe_data.csv",
                               "high-density polyethylene (solid)",
                               "pyRheo demos/demo_relaxation_polyethylene.ipynb: fractional "
                               "Zener solid, G_p = 1.318e8 Pa (equilibrium), G_s = 2.600e8 Pa, "
                               "V = 1.333e9, alpha = 0.457", 131773033.840104),
    "pyrheo_pp_relaxation": ("demos/data/polypropylene/stressrelaxation_pp_data.csv",
                             "polypropylene (solid)",
                             "pyRheo demos/demo_relaxation_polypropylene.ipynb: fractional "
                             "Zener solid, G_p = 1.202e8 Pa (equilibrium), G_s = 2.644e8 Pa, "
                             "V = 1.555e9, alpha = 0.377", 120226529.91848288),
    "pyrheo_liquidfoam_relaxation": ("demos/data/shaving_foam/stressrelaxation_liquidfoam_data"
                                     ".csv", "shaving foam (liquid foam)",
                                     "pyRheo demos/demo_relaxation_liquidfoam.ipynb (last 50 "
                                     "samples left out there): fractional Maxwell, G = 178.1, "
                                     "V = 29869, alpha = 0.942, beta = 0.111"),
}

#: sheet (sample) of the wood spreadsheets -> (spreadsheet path, stem)
WOOD_SHEETS = {
    "1-mLR2-2-8": ("ve_creep_python_routine/Creep_Tests_Dataset/LR_samples_results.xlsx",
                   "wood_spruce_LR_2-2-8_creep"),
    "1-mRT1-38-9+10": ("ve_creep_python_routine/Creep_Tests_Dataset/RT_samples_results.xlsx",
                       "wood_spruce_RT_38-9+10_creep"),
    "1-mTR1-25-15+16": ("ve_creep_python_routine/Creep_Tests_Dataset/TR_samples_results.xlsx",
                        "wood_spruce_TR_25-15+16_creep"),
}


def _source_bytes(root, commit, path):
    """The bytes of ``path`` in a clone: its work tree, else ``git show commit:path``."""
    root = Path(root)
    if (root / path).is_file():
        return (root / path).read_bytes()
    return subprocess.run(["git", f"--git-dir={root}", "show", f"{commit}:{path}"],
                          check=True, capture_output=True).stdout


def _two_columns(text, skip):
    """(x, y) of a whitespace-separated two-or-more-column text after ``skip`` lines."""
    rows = [line.split() for line in text.splitlines()[skip:] if line.strip()]
    rows = [r for r in rows if len(r) >= 2]
    return (np.array([float(r[0]) for r in rows]), np.array([float(r[1]) for r in rows]))


def _write(stem, metadata, header, columns):
    lines = [f"# {key}: {value}" for key, value in metadata.items() if value is not None]
    lines.append(",".join(header))
    lines += [",".join(f"{v:.10g}" for v in row) for row in zip(*columns, strict=True)]
    (OUT / f"{stem}.csv").write_text("\n".join(lines) + "\n", encoding="utf-8")
    print(f"{stem}.csv: {len(columns[0])} rows")


def _provenance(source, path):
    url, commit, licence = source
    return {"source": f"{url} {path}", "source_commit": commit, "licence": licence}


def _plate():
    return {"specimen_height_m": f"{PLATE_GAP_M:g}", "specimen_diameter_m": f"{PLATE_DIAMETER_M:g}",
            "geometry": "nominal plate (gap 1 mm, diameter 25 mm): the source gives a "
                        "compliance or modulus, not the geometry"}


def convert_pyrheo(root):
    for stem, (path, sigma0, material, temp, expect, number, fit) in PYRHEO_CREEP.items():
        t, compliance = _two_columns(_source_bytes(root, PYRHEO[1], path).decode(), 1)
        metadata = {"sample_id": stem, "material": material,
                    "temperature_C": temp, **_provenance(PYRHEO, path), **_plate(),
                    "force_N": f"{sigma0 * PLATE_AREA_M2:.10g}",
                    "conversion": f"strain = sigma0 J(t), sigma0 = {sigma0:g} Pa (nominal); "
                                  "force = sigma0 A",
                    "expect": expect,
                    "source_quantity": number[0] if number else None,
                    "source_value": f"{number[1]:.10g}" if number else None,
                    "source_value_from": "published fit" if number else None,
                    "source_fit": fit}
        _write(stem, metadata, ["time_s", "strain"], [t, sigma0 * compliance])
    for stem, (path, material, fit, *equilibrium) in PYRHEO_RELAXATION.items():
        t, modulus = _two_columns(_source_bytes(root, PYRHEO[1], path).decode(), 1)
        force = modulus * RELAXATION_STRAIN * PLATE_AREA_M2
        metadata = {"sample_id": stem, "material": material, **_provenance(PYRHEO, path),
                    **_plate(),
                    "displacement_mm": f"{RELAXATION_STRAIN * PLATE_GAP_M * 1e3:g}",
                    "conversion": f"step strain {RELAXATION_STRAIN:g} (nominal): displacement "
                                  "= strain h, force = G(t) strain A",
                    "expect": "relaxation",
                    "source_quantity": "Ge_Pa" if equilibrium else None,
                    "source_value": f"{equilibrium[0]:.10g}" if equilibrium else None,
                    "source_value_from": "published fit" if equilibrium else None,
                    "source_fit": fit}
        _write(stem, metadata, ["time_s", "force_N"], [t, force])


def convert_reptate(root):
    sigma0 = 10.0  # Pa, the files' own stress=10
    path = "data/Creep/CM3_Creep.creep"
    t, strain = _two_columns(_source_bytes(root, REPTATE[1], path).decode(), 3)
    tail = t >= t[-1] / 10
    slope = np.polyfit(t[tail], strain[tail], 1)[0]
    metadata = {"sample_id": "reptate_cm3_creep", "material": "polyethylene melt CM3 "
                "(shear creep)", "temperature_C": 150, **_provenance(REPTATE, path), **_plate(),
                "force_N": f"{sigma0 * PLATE_AREA_M2:.10g}",
                "conversion": "strain = the file's strain gamma(t) under its stress = 10 Pa; "
                              "force = sigma0 A",
                "expect": "flow", "source_quantity": "eta0_Pa_s",
                "source_value": f"{sigma0 / slope:.6g}", "source_value_from": "the source's data",
                "source_fit": "no fit shipped; the physical expectation is terminal flow, and "
                              "the number is sigma0 over the slope of the source's strain over "
                              "its last decade of time (computed by tools/convert_real_data.py)"}
    _write("reptate_cm3_creep", metadata, ["time_s", "strain"], [t, strain])
    path = "data/Creep/CM3_CreepRecovery.creep"
    t, strain = _two_columns(_source_bytes(root, REPTATE[1], path).decode(), 3)
    plateau = float(np.mean(strain[-5:]))
    metadata = {"sample_id": "reptate_cm3_recovery", "material": "polyethylene melt CM3 "
                "(recovered strain after a 10 Pa creep)", "temperature_C": 150,
                **_provenance(REPTATE, path), **_plate(),
                "force_N": f"{sigma0 * PLATE_AREA_M2:.10g}",
                "conversion": "strain = the recovered strain gamma_r(t) after unloading 10 Pa, "
                              "written as the step response of 10 Pa (superposition: "
                              "gamma_r = sigma0 (J(t) - t/eta0), the recoverable compliance)",
                "expect": "no-flow", "source_quantity": "Je0_1_Pa",
                "source_value": f"{plateau / sigma0:.6g}", "source_value_from": "the source's data",
                "source_fit": "no fit shipped; the physical expectation is a recovery with no "
                              "flow that plateaus at the steady-state compliance Je0 = "
                              "gamma_r(inf)/sigma0 (the mean of the last 5 samples)"}
    _write("reptate_cm3_recovery", metadata, ["time_s", "strain"], [t, strain])


def convert_wood(root):
    import io

    import openpyxl

    books = {}
    for sheet, (path, stem) in WOOD_SHEETS.items():
        if path not in books:
            data = _source_bytes(root, WOOD[1], path)
            books[path] = openpyxl.load_workbook(io.BytesIO(data), read_only=True)
        rows = list(books[path][sheet].iter_rows(values_only=True))
        info = {r[0]: r[1] for r in rows[:21] if r and r[0]}
        start = next(i for i, r in enumerate(rows) if r and r[0] == "Time [h]") + 1
        data_rows = [r for r in rows[start:] if r and r[0] is not None]
        t_h = np.array([float(r[0]) for r in data_rows])
        strain = np.array([float(r[1]) for r in data_rows])
        area_m2 = info["Area [mm^2]"] * 1e-6
        compliances = [info[f"Compliance_{i} [MPa^-1]"] * 1e-6 for i in range(1, 5)]  # 1/Pa
        metadata = {"sample_id": stem, "material": f"spruce wood strip, {info['Sample Type']} "
                    f"(tensile creep), RH {info['Nominal RH [%]']} %, loading degree "
                    f"{info['Nominal Loading Degree [-]']}",
                    **_provenance(WOOD, f"{path} sheet {sheet}"),
                    "specimen_height_m": f"{WOOD_HEIGHT_M:g}",
                    "specimen_diameter_m": f"{math.sqrt(4 * area_m2 / math.pi):.8g}",
                    "geometry": f"the strip's cross-section {info['Area [mm^2]']:.5g} mm2 as an "
                                "equivalent diameter; nominal gauge height 10 mm",
                    "force_N": f"{info['Creep Load [N]']:.8g}",
                    "conversion": "strain = the source's creep strain (elastic strain at "
                                  "loading removed), time [h] -> [s]; force = the creep load",
                    "expect": "no-flow", "source_quantity": "J_creep_inf_1_Pa",
                    "source_value": f"{sum(compliances):.6g}",
                    "source_value_from": "published fit",
                    "source_fit": "the source's Prony series (4 Kelvin-Voigt elements, "
                                  "tau = 0.1, 1, 10, 100 h, no dashpot), compliances "
                                  + ", ".join(f"{c:.4g}" for c in compliances)
                                  + " 1/Pa; the number is their sum, J(inf) of the creep part"}
        _write(stem, metadata, ["time_s", "strain"], [t_h * 3600.0, strain])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--pyrheo", help="clone of comphy-lab/pyRheo")
    parser.add_argument("--reptate", help="clone of jorge-ramirez-upm/RepTate")
    parser.add_argument("--wood", help="clone of alessiafe/Mesoscale-Creep-Evaluation-Routines")
    args = parser.parse_args()
    OUT.mkdir(parents=True, exist_ok=True)
    if args.pyrheo:
        convert_pyrheo(args.pyrheo)
    if args.reptate:
        convert_reptate(args.reptate)
    if args.wood:
        convert_wood(args.wood)


if __name__ == "__main__":
    main()
