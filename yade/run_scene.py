"""Run a peachcal scene in YADE and write what it did, for the cross-checks.

    yade -n -j1 -x yade/run_scene.py SCENE.json OUT.json

SCENE.json is written by peachcal.dem.yade.scene_json (spheres, axis-aligned
walls, ViscElMat materials, gravity, dt, record times); OUT.json gets, at each
record time, the sphere positions and every interaction (ids, penetration depth,
normal force), plus the wall-clock time of the stepping and the steps done.
Everything here is YADE's own: ViscElMat, Ip2_ViscElMat_ViscElMat_ViscElPhys,
Law2_ScGeom_ViscElPhys_Basic, NewtonIntegrator (leapfrog), HarmonicMotionEngine.
"""

import json
import math
import sys
import time

from yade import O, utils
from yade.wrapper import (Bo1_Sphere_Aabb, Bo1_Wall_Aabb, ForceEngine, ForceResetter,
                          HarmonicMotionEngine, Ig2_Sphere_Sphere_ScGeom,
                          Ig2_Wall_Sphere_ScGeom, InsertionSortCollider, InteractionLoop,
                          Ip2_ViscElMat_ViscElMat_ViscElPhys, Law2_ScGeom_ViscElPhys_Basic,
                          NewtonIntegrator, ViscElMat)

scene_path, out_path = sys.argv[1], sys.argv[2]
with open(scene_path) as fh:
    scene = json.load(fh)

mats = [O.materials.append(ViscElMat(kn=m["kn"], cn=m["cn"], ks=m["ks"], cs=m["cs"],
                                     frictionAngle=math.atan(m["mu"]), density=m["density"]))
        for m in scene["materials"]]
engines = [ForceResetter(),
           InsertionSortCollider([Bo1_Sphere_Aabb(), Bo1_Wall_Aabb()]),
           InteractionLoop([Ig2_Sphere_Sphere_ScGeom(), Ig2_Wall_Sphere_ScGeom()],
                           [Ip2_ViscElMat_ViscElMat_ViscElPhys()],
                           [Law2_ScGeom_ViscElPhys_Basic()])]
sphere_ids = []
for s in scene["spheres"]:
    b = utils.sphere(tuple(s["center"]), s["radius"], material=mats[s["material"]])
    b.state.vel = tuple(s.get("velocity", (0.0, 0.0, 0.0)))
    sphere_ids.append(O.bodies.append(b))
    if any(s.get("force", (0.0, 0.0, 0.0))):
        engines.append(ForceEngine(ids=[sphere_ids[-1]], force=tuple(s["force"])))
# walls that move alike (a box on a table) share one motion engine, as a YADE user
# would set them up: one engine a step, not one per wall
motions = {}
for w in scene["walls"]:
    wid = O.bodies.append(utils.wall(w["position"], axis=w["axis"], sense=w["sense"],
                                     material=mats[w["material"]]))
    if w["kind"] == "sine":
        assert w["frequency"] > 0
        motions.setdefault((tuple(w["amplitude"]), w["frequency"], w["phase"]), []).append(wid)
for (amplitude, frequency, phase), ids in motions.items():
    # YADE: v = -A w sin(w t + fi); peachcal: x = A (sin(w t + phase) - sin(phase))
    engines.append(HarmonicMotionEngine(A=amplitude, f=(frequency,) * 3,
                                        fi=(phase - math.pi / 2,) * 3, ids=ids))
engines.append(NewtonIntegrator(gravity=tuple(scene["gravity"]), damping=0.0))
O.engines = engines
O.dt = scene["dt"]

records, stepping = [], 0.0
for t in scene["record_times"]:
    target = int(round(t / O.dt))
    start = time.perf_counter()
    if target > O.iter:
        O.run(target - O.iter, True)
    stepping += time.perf_counter() - start
    interactions = []
    for i in O.interactions:
        if not i.isReal:
            continue
        p = i.phys
        interactions.append([i.id1, i.id2, i.geom.penetrationDepth, p.normalForce.norm(),
                             p.kn, p.cn, p.ks, p.cs, p.tangensOfFrictionAngle])
    records.append({"time": O.time, "iter": O.iter,
                    "positions": [list(O.bodies[k].state.pos) for k in sphere_ids],
                    "interactions": interactions})
with open(out_path, "w") as fh:
    json.dump({"records": records, "wall_seconds": stepping, "steps": O.iter, "dt": O.dt}, fh)
