"""The kernels' vocabulary: status codes, kinds and states, the columns of their tables,
the groups of arrays the step reads and writes, and its workspace.

Everything here is plain Python and NumPy (numba reads the constants as globals when it
compiles). Three index spaces appear in the step's arrays, and every phase's docstring
says which its arrays use:

- the body i (0 .. n - 1) and the wall j (0 .. nw - 1);
- the DOF k: body i's translation d is 3 i + d, wall j's motion along its normal is
  3 n + j, body i's spin d is 3 n + nw + 3 i + d (the spins last, so that the solve's
  vectors stop before them when no tangential dashpot couples a spin);
- the slot c, which holds a contact's history (state, shear, second element, flow, last
  force, damage record): one per sphere and wall, the first n nw (sphere i's wall j is
  slot i nw + j), and one per pair of spheres that has come within the skin of the
  contact search, added as they do (a table of a capacity the caller grows). Each slot
  has a key, its place among all pairs (i < j) taken sphere by sphere and then all
  sphere–wall pairs: every loop over contacts runs in the order of the keys;
- the place q in the step's active list ``active[:n_active]`` (active[q] is the slot):
  the step's per-contact arrays, so that the few contacts of a step sit together in
  memory whatever their slots.
"""

from collections import namedtuple

import numpy as np

from peachcal.dem.contact import LAW_FIELDS

#: the helpers of the step allocate nothing, so they are compiled without the runtime's
#: reference counts (numba's ``_nrt`` option; one that allocated would not compile):
#: with them, every call made an atomic increment and decrement per array argument,
#: about 130 a step and 17 % of the paper box's step (docs/dem.md, "Cost of a step")
HELPER = {"cache": True, "_nrt": False}
#: the contact law's terms and the step's phases are inlined into their callers when
#: compiled (numba's IR inlining): called per contact and per step, as calls they cost
#: ~30 % of the paper box's step (their arguments are many arrays)
INLINED = {"cache": True, "_nrt": False, "inline": "always"}

(OK, NONFINITE, EXCESSIVE_OVERLAP, SOLVER_FAILED, STEP_TOO_LARGE, STREAM_ENDED,
 EVENTS_FULL, SLOTS_FULL) = range(8)

# wall kinds
FIXED, SINE, TRACE, LOADED, STREAM = 0, 1, 2, 3, 4
# contact states
INACTIVE, STICK, SLIP, CLIPPED = 0, 1, 2, 3

#: the columns of the law table that the kernels name, from dem.contact.LAW_FIELDS (a
#: new field's column is LAW_FIELDS.index(name) where its term is: law.py)
KN, CN, KS, CS, MU, K_INST, KN2, CN2, C_FLOW = (LAW_FIELDS.index(name) for name in (
    "kn", "cn", "ks", "cs", "mu", "k_inst", "kn2", "cn2", "c_flow"))

# columns of the chain table (law.chain_table)
INV_K_INST, C_INST, C_KV2, INV_DEN, B_CHAIN, KV2_GAIN, FLOW_STEP = range(7)
N_CHAIN = 7

#: relative force imbalance at which the velocity solve stops (of the force scale)
SOLVE_RTOL = 1e-10
MAX_CG_ITERATIONS = 400
#: Jacobi-preconditioned CG iterations above which the block incomplete Cholesky of
#: the translations is worth its cost, and how often (steps) Jacobi alone is tried again
IC_WORTH = 1
IC_PROBE_STEPS = 100
#: while Jacobi alone keeps taking more than twice the factorization's iterations (+1),
#: the trials come at twice the interval each time, up to this many steps
IC_PROBE_MAX_STEPS = 1600
#: a factorization serves as the preconditioner of later solves while the contacts of
#: the solve and their dashpots are those it was made for, for at most this many steps
#: (only the normals have turned since: the preconditioner is then inexact, still
#: symmetric positive definite, and the CG's tolerance is unchanged)
IC_REFRESH_STEPS = 20
MAX_STATE_PASSES = 6
MAX_STATE_CHANGES = 2
#: share of the force scale below which a contact's force counts as nil
CLIP_BAND = 1e-6
#: largest overlap and largest move in one step, as shares of the radius
MAX_OVERLAP_SHARE = 0.5
MAX_MOVE_SHARE = 0.2
#: a gap below this share of the radius is round-off: the bodies touch
TOUCH_TOLERANCE = 1e-9
#: round-off allowance of the cheap apart test, as a share of the radius
REACH_SLACK = 1e-9
#: the skin of the candidate list, as a share of the smallest radius: a slot whose gap is
#: wider than this (and has nothing to relax) is left out of the contact loop until some
#: body or wall has moved far enough to close it
SKIN_SHARE = 0.15
#: a contact is lost when its gap opens wider than this share of the smaller radius
#: (3 um for a peach): every lift-off counts, touching neighbours at rest do not
IMPACT_GAP_SHARE = 1e-4

#: an episode: its start [s], peak normal force [N], the slot's dissipated energy at its
#: start [J] (an ended one's EV_ENERGY is what it dissipated since), whether an impact
#: began it (1) or the record's start (0), and the approach speed then [m/s]
EP_START, EP_PEAK, EP_ENERGY, EP_IMPACT, EP_SPEED = range(5)
EV_SLOT, EV_START, EV_END, EV_PEAK, EV_ENERGY, EV_IMPACT, EV_SPEED = range(7)

# the energy record (docs/dem.md, "Energy ledger"): energies after the last call [J], then
# the ledger since its start: work put in, physical dissipation, the scheme's own
# dissipation, the mechanical energy at the start and whether that start is recorded
E_KINETIC, E_ELASTIC, E_POTENTIAL, E_WORK, E_DISSIPATED, E_SCHEME, E_START, E_STARTED = range(8)
N_ENERGY = 8

#: the kernel's inputs, grouped; built in one place (scene.PackedScene.kernel_inputs)
Bodies = namedtuple("Bodies", "pos vel angvel radius mass inertia free ext_force")
Walls = namedtuple("Walls", "point normal kind amp freq phase tab_t tab_v tab_n mass s sdot")
Laws = namedtuple("Laws", "mat_s mat_w law_index table")
#: the slots (their capacity: the arrays' length): the pair (a, b, wall), state, shear,
#: second element, flow and last force; the key of each, the number in use (used[0]),
#: the hash table of keys to slots (-1: empty) and the slots in the order of their keys
Slots = namedtuple("Slots", "a b wall state shear delta2 dflow fprev key used table order")
Clock = namedtuple("Clock", "time gravity u_prev energy counters")
#: per slot, since the record's start: the energy its dashpots, sliding and clipping
#: dissipated [J], whether it is apart now (1) or touching (0), and its current
#: contact episode (EP_* columns); the episodes that ended, one row each (EV_*
#: columns) in events, n_events[0] of them. A slot's peak force and impacts are its
#: episodes' (dem.run.Simulation.contact_totals)
Damage = namedtuple("Damage", "dissipated apart episode events n_events")

# --- the workspace: the step's own arrays, allocated once per scene -------------------
#: per DOF (k): the diagonal mass, its inverse, the bodies' constant loads, the velocity
#: u and the solve's right-hand side, Jacobi diagonal, its inverse (0 off the coupled
#: DOFs) and coupling marks, and the CG's vectors
Dofs = namedtuple("Dofs", "mass inv_mass load u rhs diag inv_diag coupled r z p ap")
#: per place q in the active list: the slot, normal (a to b), lever arms, overlap, the
#: prescribed wall's velocity, the explicit normal force and the chain's dashpot, the
#: dashpots of this pass, the slip force and the tangential force the solve applied, the
#: trial state, whether the contact is speculative (a gap the step can close), its state
#: changes, and its relative velocity (tangential contacts) and normal part; the plain
#: normal dashpots packed for the solve (DOFs, normal, h b) and the others' places
Contacts = namedtuple("Contacts", "active nrm la lb delta vwall a_expl b_full b_eff cs_eff "
                                  "f_tan f_used trial speculative flips wrel wrel_n "
                                  "plain_dof plain_n plain_hb general")
#: the block incomplete Cholesky of the translations (solve.factor_translations): per
#: body its membership, pivot block and inverse; per slot its lower block and the stamp,
#: dashpot and tangential dashpot it was made with; the elimination's pairs and bodies
Factor = namedtuple("Factor", "in_ic stamp b cs block block_inv lower pairs bodies count")
#: the contact search: per slot its law row and whether it is tangential, the Verlet
#: list (candidates, built: [valid, builds]) with the positions and wall displacements of
#: its build, the dormant keys and the list the contact loop visits (looked); per wall
#: the smallest dormant key, its travel and threshold; per axis the travel and speeds;
#: the cell list of the pair search (per cell its first body in cell_body, per body its
#: cell) and the keys it found
Search = namedtuple("Search", "slot_law tangential candidates built pos_ref wdisp_ref "
                              "dormant looked min_wall_key travel_axis speed_axis "
                              "wall_travel wall_awake cell_start cell_body body_cell found")
#: per wall: displacement at the step's start and end, one step back, the velocity over
#: the step and over the last one
Motion = namedtuple("Motion", "wdisp0 wdisp1 wdisp_back wvel wvel_last")
#: the workspace: the groups above, the chain table of the call's step (per law row),
#: the scalars that live across the steps of a call, in ``count`` (the integer entries
#: N_MOVING .. HAS_LOADED; TANGENTIAL_LAWS, set with the workspace: whether any pair of
#: the scene's materials has a tangential spring or dashpot) and ``level`` (the real
#: ones, ACCEL_SCALE .. TRAVEL_BUILD), and a scratch vector (3,)
Workspace = namedtuple("Workspace", "dofs contacts factor search motion chain count level "
                                    "scratch")

(N_MOVING, N_CANDIDATES, N_LOOKED, LOOKED_VALID, LOOKED_BUILD, PREFER_IC, SINCE_PROBE,
 PROBE_EVERY, IC_STEP, IC_EPOCH, IC_N, IC_GOOD, IC_FRESH, HAS_LOADED,
 TANGENTIAL_LAWS) = range(15)
N_COUNT = 15
(ACCEL_SCALE, REACH_FIXED, BODY_FORCE_SCALE, SKIN, SLACK, MIN_PAIR_KEY, TRAVEL,
 TRAVEL_BUILD) = range(8)
N_LEVEL = 8


def workspace(n_bodies, n_walls, n_slots, n_laws, tangential_laws):
    """The step's arrays for a scene of these sizes (``n_slots``: the slot table's
    capacity); step.advance fills them per call."""
    n_dof = 6 * n_bodies + n_walls
    n_cells = 4 * n_bodies + 64
    count = np.zeros(N_COUNT, np.int64)
    count[TANGENTIAL_LAWS] = 1 if tangential_laws else 0
    return Workspace(
        Dofs(*(np.zeros(n_dof) for _ in range(7)), np.zeros(n_dof, np.int64),
             *(np.zeros(n_dof) for _ in range(4))),
        Contacts(np.zeros(n_slots, np.int64), np.zeros((n_slots, 3)), np.zeros(n_slots),
                 np.zeros(n_slots), np.zeros(n_slots), np.zeros((n_slots, 3)),
                 np.zeros(n_slots), np.zeros(n_slots), np.zeros(n_slots), np.zeros(n_slots),
                 np.zeros((n_slots, 3)), np.zeros((n_slots, 3)), np.zeros(n_slots, np.int64),
                 np.zeros(n_slots, np.bool_), np.zeros(n_slots, np.int64),
                 np.zeros((n_slots, 3)), np.zeros(n_slots), np.zeros((n_slots, 2), np.int64),
                 np.zeros((n_slots, 3)), np.zeros(n_slots), np.zeros(n_slots, np.int64)),
        Factor(np.zeros(n_bodies, np.int64), np.zeros(n_slots, np.int64), np.zeros(n_slots),
               np.zeros(n_slots), np.zeros((n_bodies, 9)), np.zeros((n_bodies, 9)),
               np.zeros((n_slots, 9)), np.zeros((n_slots, 3), np.int64),
               np.zeros(n_bodies, np.int64), np.zeros(2, np.int64)),
        Search(np.zeros(n_slots, np.int64), np.zeros(n_slots, np.bool_),
               np.zeros(n_slots, np.int64), np.zeros(2, np.int64), np.zeros((n_bodies, 3)),
               np.zeros((n_walls, 3)), np.zeros(n_slots), np.zeros(n_slots, np.int64),
               np.zeros(n_walls), np.zeros(3), np.zeros(3), np.zeros(n_walls),
               np.zeros(n_walls), np.zeros(n_cells + 1, np.int64),
               np.zeros(n_bodies, np.int64), np.zeros(n_bodies, np.int64),
               np.zeros(n_slots, np.int64)),
        Motion(*(np.zeros((n_walls, 3)) for _ in range(5))),
        np.zeros((n_laws, N_CHAIN)),
        count,
        np.zeros(N_LEVEL),
        np.zeros(3),
    )
