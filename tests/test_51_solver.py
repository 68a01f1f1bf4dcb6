"""The velocity solve's preconditioner (kernels.solve.factor_translations, _precondition):
exact when each body touches at most one body of a higher index (the columns of a
box), symmetric positive definite where the dropped fill makes it approximate (a
cycle, a body with two higher neighbours), and what it does to the CG iterations of
a box of fruits of different materials (counted, not timed)."""

from dataclasses import replace

import numpy as np
import pytest

from peachcal.box.build import settled_box
from peachcal.box.scene import load_scene
from peachcal.dem.kernels import solve
from peachcal.dem.run import Simulation
from peachcal.files import shipped_data_dir
from tests.population import calibrated_population

H = 2.5e-3  # [s]


def _contacts(n_s, pairs, walls, rng):
    """Slot arrays for ``pairs`` (a < b) then sphere-wall contacts ``walls`` (sphere
    indices, wall 0), random unit normals and dashpots [N s/m]; as the kernel sees them
    after a pass's setup."""
    slots = [(a, b, 0) for a, b in pairs] + [(a, 0, 1) for a in walls]
    n_slots = len(slots)
    slot_a = np.array([s[0] for s in slots], np.int64)
    slot_b = np.array([s[1] for s in slots], np.int64)
    slot_wall = np.array([s[2] for s in slots], np.int64)
    nrm = rng.normal(size=(n_slots, 3))
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    b_eff = rng.uniform(2e4, 2e5, n_slots)
    cs_eff = np.where(rng.uniform(size=n_slots) < 0.5, rng.uniform(1e3, 1e4, n_slots), 0.0)
    return slot_a, slot_b, slot_wall, nrm, b_eff, cs_eff


def _translational_matrix(n_s, mass, slot_a, slot_b, slot_wall, nrm, b_eff, cs_eff):
    """The translations' block of M + h C, dense, from its definition."""
    a_tt = np.kron(np.diag(mass), np.eye(3))
    for c in range(len(slot_a)):
        n = nrm[c]
        k = H * (b_eff[c] * np.outer(n, n) + cs_eff[c] * (np.eye(3) - np.outer(n, n)))
        a, b = 3 * slot_a[c], 3 * slot_b[c]
        a_tt[a:a + 3, a:a + 3] += k
        if not slot_wall[c]:
            a_tt[b:b + 3, b:b + 3] += k
            a_tt[a:a + 3, b:b + 3] -= k
            a_tt[b:b + 3, a:a + 3] -= k
    return a_tt


def _preconditioner(n_s, pairs, walls, seed):
    """The translations' preconditioner as a dense matrix (P^-1 applied to unit
    vectors) and the translational block of M + h C it stands for."""
    rng = np.random.default_rng(seed)
    mass = rng.uniform(0.08, 0.15, n_s)
    slot_a, slot_b, slot_wall, nrm, b_eff, cs_eff = _contacts(n_s, pairs, walls, rng)
    n_slots, n_dof = len(slot_a), 6 * n_s
    active = np.arange(n_slots, dtype=np.int64)
    is_coupled = np.ones(n_dof, np.int64)
    free = np.ones(n_dof)
    in_ic = np.zeros(n_s, np.int64)
    block, block_inv = np.zeros((n_s, 9)), np.zeros((n_s, 9))
    lower = np.zeros((n_slots, 9))
    ic_pairs, ic_bodies = np.zeros((n_slots, 3), np.int64), np.zeros(n_s, np.int64)
    ic_count = np.zeros(2, np.int64)
    ok = solve.factor_translations(H, n_s, mass, free, is_coupled, active, n_slots,
                                      slot_a, slot_b, slot_wall, nrm, b_eff, cs_eff, in_ic,
                                      block, block_inv, lower, ic_pairs, ic_bodies, ic_count)
    assert ok
    inv_diag = np.ones(n_dof)
    translations = np.arange(3 * n_s)  # the DOFs are laid out translations first
    p_inv = np.zeros((3 * n_s, 3 * n_s))
    z = np.zeros(n_dof)
    for col, k in enumerate(translations):
        r = np.zeros(n_dof)
        r[k] = 1.0
        solve._precondition(r, z, n_dof, inv_diag, True, block_inv, lower, ic_pairs,
                              ic_bodies, ic_count)
        p_inv[:, col] = z[translations]
    a_tt = _translational_matrix(n_s, mass, slot_a, slot_b, slot_wall, nrm, b_eff, cs_eff)
    return p_inv, a_tt


@pytest.mark.parametrize("pairs, walls", [
    ([(0, 1)], [0]),                                 # a column: floor, lower, upper
    ([(0, 3), (1, 4), (2, 5)], [0, 1, 2]),           # three columns
    ([(0, 2), (1, 2), (2, 3), (3, 4)], [0, 1]),      # two fruits under one, a stack on it
])
def test_exact_when_each_body_has_one_higher_neighbour(pairs, walls):
    n_s = 1 + max(max(p) for p in pairs)
    p_inv, a_tt = _preconditioner(n_s, pairs, walls, seed=len(pairs))
    np.testing.assert_allclose(p_inv @ a_tt, np.eye(3 * n_s), atol=1e-9)


def test_symmetric_positive_definite_where_approximate():
    # a ring of four, a triangle, and a body under two others: the dropped fill makes
    # it approximate, not wrong
    pairs = [(0, 1), (1, 2), (2, 3), (0, 3), (3, 4), (4, 5), (3, 5), (5, 6), (5, 7)]
    p_inv, a_tt = _preconditioner(8, pairs, [0, 2, 6], seed=7)
    np.testing.assert_allclose(p_inv, p_inv.T, rtol=1e-9, atol=1e-12 * np.abs(p_inv).max())
    assert np.linalg.eigvalsh(0.5 * (p_inv + p_inv.T)).min() > 0
    # and it still preconditions: the spread of P^-1 A is far below that of A
    eig = np.linalg.eigvals(p_inv @ a_tt).real
    assert eig.max() / eig.min() < 0.1 * np.linalg.cond(a_tt)


def test_fruits_of_different_materials_take_few_iterations():
    """Per-fruit materials make every column of the box a different 2-DOF chain: with
    Jacobi alone CG needed ~15 iterations per step, with the block incomplete Cholesky
    (exact on columns) one or two."""
    params = calibrated_population(rng_seed=3, cv=0.3)
    config = replace(load_scene(shipped_data_dir() / "scenes" / "pinto2018.yaml"),
                     material="per-fruit", columns=3, rows=2)
    scene, _ = settled_box(config, params, seed=1, settle=5.0)
    sim = Simulation(scene)
    sim.run_until(2.0)
    _, iterations, passes = sim.packed.counters
    assert iterations / passes <= 2.5
