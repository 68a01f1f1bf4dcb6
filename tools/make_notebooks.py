"""Write the notebooks in notebooks/ from the cell sources below (unexecuted; CI
executes them with nbmake). Edit here, then run ``python tools/make_notebooks.py``."""

from pathlib import Path

import nbformat as nbf

ROOT = Path(__file__).resolve().parents[1] / "notebooks"

LAB_FITS = [
    ("md", """# 01 — Lab fits: creep and shear-box friction

From the two lab tests of Pinto & Ferraz (2018) to contact parameters with honest
standard errors and one `params.yaml`.

The shipped lab files are **synthetic** (made by `tools/make_data.py`, seed 2018,
emulating the paper's tests: 2.5 N on a 12 × 10 mm cylinder of flesh, 300 s at
10 Hz, and a shear box in the paper's raw-mass form). Some creep specimens carry a
physical effect a plain Kelvin–Voigt fit misses; the files do not say which."""),
    ("code", """import tempfile
from pathlib import Path

import pandas as pd

from peachcal.files import dump_yaml, shipped_data_dir, write_atomic
from peachcal.lab.documents import creep_document, friction_document, fruit_section
from peachcal.lab.fit import fit_creep, fit_friction
from peachcal.lab.load import read_creep_csv, read_friction_csv
from peachcal.params import load_params, merge_params
from peachcal.report import figures

data = shipped_data_dir()
sorted(p.name for p in (data / "creep").glob("*.csv"))"""),
    ("md", """## Creep: the Kelvin–Voigt model of the paper

x(t) = F/k · (1 − exp(−t/t_rel)), t_rel = b/k. A file with a `force_N` column is
fitted by Boltzmann superposition of the model's creep compliance over the real
load history (baseline, ramp, hold, recovery), not as a step."""),
    ("code", """tests = [read_creep_csv(p) for p in sorted((data / "creep").glob("*.csv"))]
fits = [fit_creep(t, "kv") for t in tests]
table = pd.DataFrame([{
    "specimen": f.test.sample_id,
    "load": "step" if f.test.step_load else "history",
    "k [N/m]": f.parameters["k"].value, "se k": f.parameters["k"].stderr,
    "b [N s/m]": f.parameters["b"].value, "se b": f.parameters["b"].stderr,
    "t_rel [s]": f.parameters["t_rel"].value,
    "corr(k,b)": f.correlations["k,b"],
    "E [kPa]": f.moduli["E"].value / 1e3,
    "RMSE [µm]": f.statistics["rmse"] * 1e6,
    "structured": f.residual_tests["structured"],
} for f in fits])
table.round(4)"""),
    ("code", "figures.creep_figure(fits)"),
    ("md", """Three residuals are structured (runs and Ljung–Box tests at 0.005 together) and two
orders of magnitude above the 2 µm sensor noise: the plain KV contact misses
something in those specimens. The richer models fit on request; here the
information criteria of each model on each structured specimen (lower is
better). Choosing between them automatically, and naming the effect, is the
diagnosis (next section)."""),
    ("code", """rows = []
for t, f in zip(tests, fits):
    if not f.residual_tests["structured"]:
        continue
    for model in ("kv", "kv-instant", "burgers", "kv2"):
        g = fit_creep(t, model)
        rows.append({"specimen": t.sample_id, "model": model, "AIC": g.statistics["aic"],
                     "RMSE [µm]": g.statistics["rmse"] * 1e6,
                     "structured": g.residual_tests["structured"]})
pd.DataFrame(rows).round(2)"""),
    ("md", """## Diagnosis: which effect does the KV contact miss?

Each catalogue effect is fitted as an augmented model; it is named when it lowers
the BIC by at least 10 and leaves a white residual. `ambiguous_with` lists what the
data cannot tell apart (a step test without a baseline cannot separate an
instantaneous spring from a sensor offset; without a recovery segment, flow from
drift)."""),
    ("code", """from peachcal.lab.diagnose import diagnose_creep
from peachcal.report.diagnosis import findings

rows = []
for t, f in zip(tests, fits):
    d, best = diagnose_creep(t, f)
    said = findings(d)
    rows.append({"specimen": t.sample_id, "effects": ", ".join(d["effects"]) or "-",
                 "ambiguous with": ", ".join(d["ambiguous_with"]) or "-",
                 "RMSE before [µm]": d["before"]["rmse"] * 1e6,
                 "RMSE after [µm]": d["after"]["rmse"] * 1e6,
                 "cannot be told from": said["cannot_tell_from"],
                 "to tell them apart, measure": said["measure_next"]})
pd.DataFrame(rows).round(2)"""),
    ("md", "## Population: the biological spread across specimens"),
    ("code", """doc = creep_document(fits)
pd.DataFrame(doc["population"]["parameters"]).T"""),
    ("md", """## Shear-box friction

Coulomb F = mu·N by regression through the origin, from the raw masses of the
paper's method (peach mass in the upper frame; mass in the hanging container,
plus the container, minus the tare that moves the empty frame)."""),
    ("code", """friction = fit_friction([read_friction_csv(data / "friction" / "shear_box.csv")])
print(f"mu = {friction.mu.value:.4f} ± {friction.mu.stderr:.4f}, "
      f"95 % CI {friction.mu_ci95[0]:.4f}–{friction.mu_ci95[1]:.4f} (the paper: 0.512)")
figures.friction_figure(friction)"""),
    ("md", "## One params.yaml for every later step"),
    ("code", """out = Path(tempfile.mkdtemp()) / "params.yaml"
params = merge_params(out, {"creep": doc, "fruit": fruit_section(tests)})
write_atomic(out, dump_yaml(params))
params = merge_params(out, {"friction": friction_document(friction)})
write_atomic(out, dump_yaml(params))
loaded = load_params(out)
assert loaded == params
print(list(loaded))
print(dump_yaml({"creep": {"parameters": loaded["creep"]["parameters"]}}))"""),
]


DEM_CALIBRATION = [
    ("md", """# 02 — The embedded DEM and the calibration of its creep test

The paper ran its creep test inside YADE and corrected the inputs by hand until
the DEM curve overlaid the fitted one. peachcal does it with its own Numba DEM,
whose integrator treats the dashpots implicitly (docs/dem.md): stable and
accurate at steps far beyond the explicit limit 2m/c that the paper's 8e-6 s
already violates. The lab data are the shipped **synthetic** files."""),
    ("code", """import warnings

import numpy as np
import pandas as pd

from peachcal.calibrate import calibrate_dem, dem_sections
from peachcal.dem.builders import PAPER_FRUIT, PAPER_WOOD, pressed_sphere
from peachcal.dem.contact import combine, stability_dt
from peachcal.dem.run import Simulation
from peachcal.files import dump_yaml, shipped_data_dir
from peachcal.lab.documents import creep_document, friction_document, fruit_section
from peachcal.lab.fit import fit_creep, fit_friction
from peachcal.lab.load import read_creep_csv, read_friction_csv
from peachcal.report import figures

warnings.simplefilter("ignore")
data = shipped_data_dir()
tests = [read_creep_csv(p) for p in sorted((data / "creep").glob("*.csv"))]
params = {"creep": creep_document([fit_creep(t, "kv") for t in tests]),
          "friction": friction_document(
              fit_friction([read_friction_csv(data / "friction" / "shear_box.csv")])),
          "fruit": fruit_section(tests)}
{k: round(v["value"], 1) for k, v in params["creep"]["parameters"].items()}"""),
    ("md", """## Why the paper's step is too large, and ours is not

For a fruit on wood, K = 943.86 N/m and C = 38750 N s/m (YADE's series rule with
wood's c_n = 0 skipped). An explicit scheme needs dt < 2m/C; the implicit dashpot
moves the limit to about twice the retardation time."""),
    ("code", """law = combine(PAPER_FRUIT, PAPER_WOOD)
mass = pressed_sphere().masses[0]
sim = Simulation(pressed_sphere())
pd.Series({"explicit limit 2m/C [s]": 2 * mass / law.cn,
           "paper's dt [s]": 8e-6,
           "peachcal stability limit [s]": stability_dt(law, mass),
           "peachcal automatic dt [s]": sim.dt})"""),
    ("md", """## Check: a sphere pressed on a plate follows the Kelvin–Voigt creep curve

At the automatic step (0.08 s, 10 000 times the paper's) the error stays below
0.1 % of F/K."""),
    ("code", """times = np.linspace(0, 300, 301)[1:]
out = np.array(sim.record(times, lambda p: (p.time[0], p.overlap(0, 0, wall=True))))
exact = 2.5 / law.kn * (1 - np.exp(-out[:, 0] * law.kn / law.cn))
print(f"largest error: {np.max(np.abs(out[:, 1] - exact)) / (2.5 / law.kn):.1e} of F/K "
      f"in {sim.steps} steps, {sim.wall_time:.3f} s")"""),
    ("md", """## Calibration: the DEM creep test iterated until it overlays the fit

The specimen is one sphere of its volume between a fixed base and a loaded
platen: two contacts in series, so the fitted k used naively as k_n gives twice
the creep. The optimizer finds the inputs that close the gap."""),
    ("code", """result = calibrate_dem(params)
sections = dem_sections(result, params)
print(f"rmse_rel {result.rmse_rel_initial:.1%} (naive) -> {result.rmse_rel:.1e} in "
      f"{result.iterations} iterations, {result.dem_runs} DEM runs, {result.wall_time:.1f} s")
pd.DataFrame({"naive": result.initial_inputs, "calibrated": result.inputs})"""),
    ("code", "figures.calibration_figure(result)"),
    ("md", "The `dem` section that simulate-box will read:"),
    ("code", """shown = {k: sections["dem"][k] for k in ("kn", "cn", "mu", "dt")}
print(dump_yaml({"dem": shown}))"""),
]


BOX_VIBRATION = [
    ("md", """# 03 — The box of peaches on the vibrating table, and validation

The paper's main experiment: 24 peaches in two layers of 12 in a wooden box on a
table vibrating at 12 Hz and 1 mm, deformations at three contact points (PCT1:
lower fruit on the bottom; PCT2: upper side of a lower fruit; PCT3: lower side of
an upper fruit). The scene file `data/scenes/pinto2018.yaml` lists every value the
paper does not give as an assumption. The lab data behind params.yaml are the
shipped **synthetic** files.

To keep the notebook quick in CI, the run here vibrates for 3600 s (one snapshot)
instead of 7200 s; `peachcal simulate-box` runs the full 7200 s in about a minute."""),
    ("code", """import tempfile
import warnings
from pathlib import Path

import pandas as pd

from peachcal.box.run import run_box
from peachcal.box.scene import load_scene
from peachcal.box.validate import validate
from peachcal.demo import LabPipeline
from peachcal.report import figures

warnings.simplefilter("ignore")
lab = LabPipeline()  # fit-creep, fit-friction and calibrate-dem on the shipped data
data, params = lab.data, lab.params
config = load_scene(data / "scenes" / "pinto2018.yaml")
pd.Series(config.assumptions)"""),
    ("md", """## One material for all fruits (the paper's setup)

Every fruit gets the calibrated contact of the population mean; the deformations
are then the same at every position, and they equal the static load over the
contact stiffness: a Kelvin–Voigt contact saturates within a few retardation times
(37 s) and the 12 Hz load is filtered out."""),
    ("code", """runs = Path(tempfile.mkdtemp())
config.snapshots = [3600.0]
single = run_box(params, config, runs / "single")
pd.DataFrame(single["snapshots"]["3600"]).T"""),
    ("md", """## Per-fruit material and sampled diameters

The measured spread across the 12 positions (0.29–1.16 mm at PCT1 after 60 min)
is biological: each fruit draws its stiffness and damping from the creep
population (log-normal, with its k–b correlation) and its diameter from the
paper's 59.11 mm, CV 3 % (seeded)."""),
    ("code", """config.diameters, config.material = "sampled", "per-fruit"
spread = run_box(params, config, runs / "per-fruit", seed=2018)
print(f"{spread['steps']} steps of {spread['dt_s']:.3g} s, {spread['sim_time_s']:g} sim-s "
      f"in {spread['wall_time_s']:.1f} s wall")
pd.DataFrame(spread["snapshots"]["3600"]).T"""),
    ("code", """frame = pd.read_csv(runs / "per-fruit" / "deformations.csv")
figures.box_map_figure(frame, config)"""),
    ("md", """## Validation against the paper's measured ranges

The paper publishes only the range of the 12 positions per PCT and duration.
The measured deformations were taken 24 h after the test: they are what
*remained*. A Kelvin–Voigt contact recovers fully when unloaded (`permanent_mm`
is zero) and gives the same deformation at every duration, while the measured
maxima grow with duration: that structured residual is where the loop must be
closed (notebook 04, `peachcal close-loop`)."""),
    ("code", """doc, ranges = validate(runs / "per-fruit", data / "box" / "pinto2018_ranges.csv")
pd.DataFrame({pct: {k: v for k, v in per["3600"].items()}
              for pct, per in doc["metrics"].items()}).T"""),
    ("code", "figures.box_ranges_figure(frame, ranges)"),
]


CLOSE_THE_LOOP = [
    ("md", """# 04 — Close the loop: residual → effect → add it → error before and after

At every level of the pipeline the residual of the model against the measurement
is tested for structure, traced to an effect of the catalogue (docs/formats.md) the
model lacks, the effect is added, and the error is reported before and after. The
shipped lab files are **synthetic** (`tools/make_data.py`, seed 2018); the box
measurement is the paper's own (ranges, 24 h after the test)."""),
    ("code", """import tempfile
import warnings
from pathlib import Path

import pandas as pd

from peachcal.box.close_loop import close_loop
from peachcal.box.scene import load_scene
from peachcal.demo import LabPipeline
from peachcal.lab.detection import flow_detection_power
from peachcal.report import figures

warnings.simplefilter("ignore")
lab = LabPipeline()  # KV fits + diagnosis, friction, DEM calibration on the shipped data
data, params = lab.data, lab.params"""),
    ("md", """## Creep level: which effect does each specimen carry?

None of the files declares an effect. The diagnosis fits each catalogue effect as
an augmented model and names it when the BIC drops by 10 or more and the residual
turns white; `ambiguous_with` lists what the data cannot separate (a step test
without a recovery segment cannot tell flow from sensor drift)."""),
    ("code", """pd.DataFrame([{
    "specimen": f.test.sample_id,
    "effects": ", ".join(f.diagnosis["effects"]) or "-",
    "ambiguous with": ", ".join(f.diagnosis["ambiguous_with"]) or "-",
    "RMSE before [µm]": f.diagnosis["before"]["rmse"] * 1e6,
    "RMSE after [µm]": f.diagnosis["after"]["rmse"] * 1e6,
} for f in lab.creep_fits]).round(2)"""),
    ("md", """### How long must a creep test be to see a flow?

Burgers specimens with the paper's k and b, 2 µm noise, 10 Hz, a step load
without recovery; the flow size is the flow over 300 s as a share of F/k. Share of
5 seeded replicates in which viscous-flow is named (`benchmarks/bench_detection.py`
prints the full grid with 20 replicates and a second noise level). Below about two
retardation times (~75 s) the flow hides in the unfinished KV creep."""),
    ("code", """power = flow_detection_power([0.005, 0.01, 0.02, 0.04], [100, 200, 300, 600],
                             [2e-6], replicates=5)
power.pivot(index="flow_share", columns="duration_s", values="named")"""),
    ("md", """## Box level: the paper's measurement

The paper's measured deformations grow with test duration and were taken 24 h
after the test, while its KV simulation gives the same values at every duration
and would recover within minutes. `close_loop` runs the calibrated KV box (the
paper's scene, one material), computes the residual per PCT and duration against
the range midpoints, traces it, adds a flow dashpot, fits its viscosity on 60 and
90 min and predicts 120 min out of sample (three box runs of 7500 s, about a
minute)."""),
    ("code", """config = load_scene(data / "scenes" / "pinto2018.yaml")
out = Path(tempfile.mkdtemp()) / "close_loop"
doc = close_loop(params, data / "box" / "pinto2018_ranges.csv", config, out, seed=2018)
print("effect:", doc["effect"]["effects"])
for line in doc["effect"]["evidence"]:
    print(" -", line)
c = doc["effect"]["added"]["c_flow"]
print(f"c_flow = {c['value']:.3g} ± {c['stderr']:.2g} N s/m; from the creep data "
      f"{c['from_creep']['value']:.3g} N s/m ({c['creep_note']})")"""),
    ("code", """rows = []
for r in doc["comparison"]:
    row = {"PCT": r["pct"], "duration [s]": r["duration_s"], "role": r["role"],
           "measured mid [mm]": r["measured"]["mean_mm"]}
    for name in ("paper_comparison", "before", "flow_creep", "after"):
        row[f"{name} error [mm]"] = r[name]["error_mm"]
    rows.append(row)
pd.DataFrame(rows).round(2)"""),
    ("code", """pd.DataFrame({name: {f"{part} mean |error| [mm]": (doc["after"] if name == "after"
                                                   else doc[name])[part]["mean_abs_error_mm"]
                      for part in ("calibration", "held_out")}
              for name in ("paper_comparison", "before", "flow_creep", "after")}).T.round(3)"""),
    ("code", "figures.close_loop_figure(doc)"),
    ("md", """Read honestly: like for like (what remains 24 h later) the KV contact leaves
nothing and misses by the whole measurement; the flow dashpot fitted on 60 and
90 min brings the mean error from about 1.0 mm to 0.4 mm at 120 min. Against the
paper's own comparison (KV under load, which is not what was measured) it is no
better at 120 min: the model's PCT1 : PCT2 ratio is 2 : 1 (twice the load), the
measured one about 1 : 1, and a linear flow grows faster from 90 to 120 min at
PCT1 than the measurement. That remaining PCT pattern is not significant with
nine range midpoints, and no catalogue effect is named for it. The flow predicted
from the creep data alone (S05, every fruit given its flow) fits PCT2 and PCT3 to
within 0.1 mm and overshoots PCT1."""),
    ("md", """## Box data with an undeclared effect: does the loop find it?

A small box (2 × 2 columns, 600/900/1200 s) with a flow dashpot of known viscosity
on every fruit, measured 24 h later with 0.03 mm gauge noise in triplicate
(`peachcal.box.synthetic.box_measurements`): the file says nothing about flow."""),
    ("code", """from peachcal.box.synthetic import box_measurements, write_box_csv

small = load_scene(data / "scenes" / "pinto2018.yaml")
small.columns = small.rows = 2
small.snapshots, small.settle, small.checkpoint_every = [600.0, 900.0, 1200.0], 100.0, 600.0
frame, _ = box_measurements(params, small, c_flow=5e6, noise=0.03, seed=3)
path = write_box_csv(out.parent / "synthetic_flow.csv", frame,
                     metadata={"generator": "peachcal.box.synthetic.box_measurements", "seed": 3})
test = close_loop(params, path, small, out.parent / "synthetic", seed=3)
c = test["effect"]["added"]["c_flow"]
print("effect:", test["effect"]["effects"], f"c_flow {c['value']:.4g} ± {c['stderr']:.2g} "
      "(truth 5e6)")
pd.DataFrame({k: {p: test[k][p]["rmse_mm"] for p in ("calibration", "held_out")}
              for k in ("before", "after")}).round(3)"""),
]

TRANSPORT = [
    ("md", """# 06 — From a shaker to a truck: random vibration, a packed box, damage

The paper shook its box on a 12 Hz sine table. A truck shakes broad-band: the ASTM
D4169 truck profile (assurance level II, 0.52 Grms, 1–200 Hz, `data/profiles/`) is
synthesized in seeded frames and streamed to the table walls (docs/transport.md).
The box is packed: fruits touch their neighbours and the walls, with a tangential
spring and Coulomb friction at the measured μ (the scene's assumptions say why
ks = 2/7 kn and no tangential dashpot). Every run writes per-fruit damage: peak
force, Hertz pressure, dissipated energy, impacts (docs/damage.md).

Three runs of the same packed box, at the same rms acceleration: the sine table,
the truck (D4169's steel-spring shape), and an *air-ride-like* truck. The last is
constructed here for illustration, not a standard: the D4169 shape with the
breakpoints below 10 Hz lowered 10 dB (an air suspension damps the body's low
peak), rescaled to the same Grms. Short trips (120 s after 60 s of settling) keep
the notebook quick; `benchmarks/bench_truck.py` runs the 2 h trip."""),
    ("code", """import tempfile
import warnings
from dataclasses import replace
from pathlib import Path

import numpy as np
import pandas as pd

from peachcal.box.run import run_box
from peachcal.box.excitation import psd_profile
from peachcal.box.scene import load_scene
from peachcal.demo import LabPipeline
from peachcal.report import figures
from peachcal.transport.profiles import sine_amplitude
from peachcal.units import G0

warnings.simplefilter("ignore")
lab = LabPipeline()
data, params = lab.data, lab.params
truck = load_scene(data / "scenes" / "truck_d4169.yaml")
truck = replace(truck, settle=60.0, snapshots=[120.0], checkpoint_every=600.0)
level_2 = psd_profile(truck)
grms = level_2.grms_g()
print(f"{level_2.name}: {grms:.3f} Grms over {level_2.band} Hz (published "
      f"{level_2.published_grms_g} g)")"""),
    ("code", """# the air-ride-like profile: the low peak lowered 10 dB, the same Grms
air = Path(tempfile.mkdtemp()) / "air_ride_like.csv"
psd = np.where(level_2.frequency < 10.0, level_2.psd * 0.1, level_2.psd) / G0**2
pd.DataFrame({"frequency_Hz": level_2.frequency, "psd_g2_Hz": psd}).to_csv(air, index=False)
runs = {
    "sine 12 Hz": replace(truck, excitation="sine", frequency=12.0,
                          amplitude=sine_amplitude(grms, 12.0)),
    "truck (D4169)": truck,
    "air-ride-like": replace(truck, profile=None, psd_csv=str(air), grms_g=grms),
}
out = Path(tempfile.mkdtemp())
summaries, damage = {}, {}
for name, config in runs.items():
    folder = out / name.split()[0]
    summaries[name] = run_box(params, config, folder, seed=6)
    damage[name] = pd.read_csv(folder / "damage.csv")
    deform = pd.read_csv(folder / "deformations.csv")
    damage[name] = damage[name].merge(
        deform.groupby("fruit_id").deformation_mm.max().rename("deformation_mm"), on="fruit_id")
    e = summaries[name]["excitation"]
    print(f"{name}: {e.get('axes', {}).get('z', e).get('grms_g'):.3f} Grms, "
          f"{summaries[name]['damage']['impacts']} impacts, energy balance "
          f"{summaries[name]['energy']['balance_rel']:.1e}")"""),
    ("md", """## The truck's signal against its profile

The Welch estimate of the acceleration the table had (after the 2 s ramp) against
the profile; the run's summary holds the largest deviation over the band."""),
    ("code", """import matplotlib.pyplot as plt

fig, ax = plt.subplots(figsize=(6, 3.6))
for name, folder in (("truck (D4169)", "truck"), ("air-ride-like", "air-ride-like")):
    table = pd.read_csv(out / folder / "excitation_psd.csv")
    ax.loglog(table.frequency_Hz, table.z_psd_g2_Hz, lw=0.8, label=f"{name}, synthesized")
    ax.loglog(table.frequency_Hz, table.target_z_psd_g2_Hz, "--", lw=1, label=f"{name}, profile")
ax.set_xlim(0.8, 250)
ax.set_ylim(1e-7, 0.1)
ax.set_xlabel("frequency [Hz]")
ax.set_ylabel("acceleration PSD [g²/Hz]")
ax.legend(fontsize=7)
z = summaries["truck (D4169)"]["excitation"]["axes"]["z"]
print(f"truck: {z['grms_g']:.3f} Grms (target {z['target_grms_g']:.3f}), PSD within "
      f"{z['psd_max_deviation_dB']:.2f} dB, kurtosis {z['kurtosis']:.2f}")"""),
    ("md", """## Deformation, impacts and damage by layer"""),
    ("code", """rows = []
for name, frame in damage.items():
    for layer, group in frame.groupby("layer"):
        rows.append({"excitation": name, "layer": "bottom" if layer == 1 else "top",
                     "deformation max [mm]": group.deformation_mm.max(),
                     "impacts per fruit": group.impacts.mean(),
                     "peak force max [N]": group.peak_force_N.max(),
                     "Hertz pressure max [kPa]": group.max_pressure_Pa.max() / 1e3,
                     "dissipated per fruit [mJ]": 1e3 * group.dissipated_J.mean()})
by_layer = pd.DataFrame(rows)
by_layer.round(3)"""),
    ("code", """truck_layers = by_layer[by_layer.excitation == "truck (D4169)"].set_index("layer")
hit = truck_layers["dissipated per fruit [mJ]"].idxmax()
ratio = truck_layers["dissipated per fruit [mJ]"].max() / max(
    truck_layers["dissipated per fruit [mJ]"].min(), 1e-12)
totals = {name: frame.dissipated_J.sum() for name, frame in damage.items()}
impacts = {name: summaries[name]["damage"]["impacts"] for name in damage}
trucks = ("truck (D4169)", "air-ride-like")
by_energy, by_impacts = min(trucks, key=totals.get), min(trucks, key=impacts.get)
print(f"On the truck the {hit} layer takes the most: {ratio:.1f}x the energy per fruit of "
      f"the other layer. (The literature reports the top layer of a stack suffering most in "
      f"transport; here the {hit} layer does.)")
print(f"At the same {grms:.2f} Grms: " + ", ".join(
    f"{n} {1e3 * totals[n]:.1f} mJ dissipated in the fruits and {impacts[n]} impacts"
    for n in totals) + ".")
print(f"By the energy the fruits absorb the {by_energy} profile is the gentler; by the "
      f"number of impacts the {by_impacts}" + (" too." if by_energy == by_impacts else
                                              ": the two measures disagree."))"""),
    ("md", """The sentences above are computed from these short runs, seed 6 (one road each:
an ensemble would give their spread). A sine of 0.52 Grms peaks at 0.73 g and
never lifts a fruit; the truck's random peaks pass 1 g, so fruits lift off and land,
which is where the impacts come from. The deformation in the table is the one at
the snapshot instant, which on a random road may fall in a flight. Peak forces of
the landings depend on the step (docs/damage.md): compare energies and impacts
rather than peak forces. At this step the impacts, the energies and the bottom
fruits' deformation agree with 16 times smaller steps to 2.4 % (over 128 roads), but
the deformation between the layers (PCT2, PCT3) comes out ~22 % low: with
friction and fruits lifting off, an upper fruit rides the lower one too often
(docs/damage.md, "Accuracy with friction")."""),
    ("code", """figures.damage_map_figure(damage["truck (D4169)"], truck)"""),
]


REAL_CURVES = [
    ("md", """# 07 — Real measured curves: a recovery, a melt's flow, a food tissue's relaxation

The lab stage on curves measured by others, shipped in `data/real/` with their sources
and licences (`data/real/README.md`; converted by `tools/convert_real_data.py`,
nothing resampled or smoothed):

- the creep **recovery** of the polyethylene melt CM3 at 150 °C under 10 Pa, 260
  log-spaced samples, from RepTate's example data (github.com/jorge-ramirez-upm/RepTate,
  `data/Creep/CM3_CreepRecovery.creep`, GPL-3.0): after a creep that reached steady
  flow, the recovered strain is the recoverable compliance, a solid's curve with **no
  flow**;
- the shear creep of a **polystyrene melt** at 175 °C, 3599 samples, from pyRheo's
  demo data (github.com/comphy-lab/pyRheo, `demos/data/polystyrene/`, GPL-3.0), whose
  authors' fit gives a flow viscosity of 268 205 Pa s;
- the stress relaxation of **fish muscle**, a food tissue, from the same pyRheo demos.

A shear rheometer's compliance J(t) is written as a creep test on a nominal plate
(gap 1 mm, diameter 25 mm: strain = sigma0 J(t), force = sigma0 A), so peachcal's
stiffnesses and dampings map back to moduli and viscosities by h/A (the fit's
`moduli`)."""),
    ("code", """import warnings

import pandas as pd

from peachcal.files import shipped_data_dir
from peachcal.lab.diagnose import diagnose_creep
from peachcal.lab.fit import fit_creep
from peachcal.lab.load import read_creep_csv
from peachcal.lab.relaxation_diagnosis import fit_relaxation_files
from peachcal.report import figures

real = shipped_data_dir() / "real"
recovery = read_creep_csv(real / "reptate_cm3_recovery.csv")
{key: recovery.metadata[key] for key in ("material", "source", "licence", "expect")}"""),
    ("md", """## A solid's recovery: the plain Kelvin–Voigt fit, then the diagnosis

The paper's single KV element misses the recovery's broad spectrum. No chain of the
catalogue leaves only noise, so the diagnosis asks what removes the dominant share of
the residual (docs/formats.md, `remaining`): here a Prony series, its modes chosen by
the BIC, without flow."""),
    ("code", """with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    base = fit_creep(recovery, "kv")
    diagnosis, kept = diagnose_creep(recovery, base)
pd.DataFrame([{"model": f.model.name, "R2": f.statistics["r2"], "rmse [m]": f.statistics["rmse"],
               "structured": f.residual_tests["structured"]} for f in (base, kept)])"""),
    ("code", """{"effects": diagnosis["effects"],
 "remaining": diagnosis["remaining"]["description"],
 "flow in the kept fit": kept.model.flow is not None,
 "retardation times [s]": [round(p.value, 3) for n, p in kept.parameters.items()
                           if n.startswith("t_rel")]}"""),
    ("code", """figures.creep_figure([base, kept])"""),
    ("md", """## A melt's terminal flow against the source's published viscosity

eta0 = b_flow · h / A (the fit's `moduli["eta_flow"]`)."""),
    ("code", """melt = read_creep_csv(real / "pyrheo_ps175_creep.csv")
with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    diagnosis, kept = diagnose_creep(melt)
published = float(melt.metadata["source_value"])
eta0 = kept.moduli["eta_flow"].value
{"effects": diagnosis["effects"], "model kept": kept.model.name,
 "eta0 [Pa s]": round(eta0), "published [Pa s]": published,
 "ratio": round(eta0 / published, 3)}"""),
    ("md", """## A food tissue's stress relaxation

`fit-relaxation --model auto`: the number of Maxwell arms chosen by the BIC, its own
diagnosis, and the creep equivalent by the exact interconversion (docs/relaxation.md).
pyRheo's authors fit a fractional Maxwell model to it (their notebook
`demo_relaxation_fishmuscle.ipynb`)."""),
    ("code", """with warnings.catch_warnings():
    warnings.simplefilter("ignore")
    fits, sections = fit_relaxation_files([real / "pyrheo_fishmuscle_relaxation.csv"],
                                          model="auto")
doc = sections["relaxation"]
{"model": doc["model"], "arms": doc["n_arms"], "R2": doc["statistics"]["r2"],
 "effects": doc["diagnosis"]["effects"],
 "creep equivalent": doc["creep_equivalent"]["model"]}"""),
]


def build(cells):
    nb = nbf.v4.new_notebook()
    nb.metadata["kernelspec"] = {"name": "python3", "display_name": "Python 3",
                                 "language": "python"}
    nb.cells = [nbf.v4.new_markdown_cell(src) if kind == "md" else nbf.v4.new_code_cell(src)
                for kind, src in cells]
    for i, cell in enumerate(nb.cells):
        cell["id"] = f"cell-{i:02d}"  # stable ids: regenerating changes nothing
    return nb


if __name__ == "__main__":
    ROOT.mkdir(exist_ok=True)
    for name, cells in (("01_lab_fits.ipynb", LAB_FITS),
                        ("02_dem_calibration.ipynb", DEM_CALIBRATION),
                        ("03_box_vibration.ipynb", BOX_VIBRATION),
                        ("04_close_the_loop.ipynb", CLOSE_THE_LOOP),
                        ("06_transport_and_damage.ipynb", TRANSPORT),
                        ("07_real_curves.ipynb", REAL_CURVES)):
        nbf.write(build(cells), ROOT / name)
        print(f"wrote {ROOT / name}")
