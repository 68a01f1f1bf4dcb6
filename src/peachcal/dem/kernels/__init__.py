"""The Numba kernels of the DEM: the only package that imports numba.

Flat float64/int64 arrays in SI, written in place; no Python objects, no I/O, no
exceptions: :func:`advance` returns a status code and dem.run raises. The modules, in
the order a step uses them:

- ``layout``: status codes, kinds, states, table columns, the input groups and the
  step's workspace, with the index spaces their arrays use;
- ``walls``: the walls' motion;
- ``contacts``: the contact search, geometry and episodes;
- ``law``: the contact law (its explicit force, Coulomb state, histories and ledger
  terms), in one place;
- ``solve``: the implicit velocity solve (assembly, CG, block incomplete Cholesky);
- ``motion``: the bodies' update and their ledger terms;
- ``histories``: the contacts after the solve;
- ``step``: :func:`advance`, the driver of the phases.
"""

from peachcal.dem.kernels import _cache  # noqa: F401  (first: the cache's stamp)
from peachcal.dem.kernels.contacts import (
    episode_row,
    index_slots,
    new_slot,
    pair_key,
    slot_of_key,
    sort_order,
    wall_key,
)
from peachcal.dem.kernels.layout import *  # noqa: F403  (the kernels' vocabulary)
from peachcal.dem.kernels.layout import workspace
from peachcal.dem.kernels.step import advance
from peachcal.dem.kernels.walls import stream_end, wall_displacements

__all__ = ["advance", "episode_row", "index_slots", "new_slot", "pair_key", "slot_of_key",
           "sort_order", "stream_end", "wall_displacements", "wall_key", "workspace"]
