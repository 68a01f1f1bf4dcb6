"""The embedded discrete-element engine: spheres, planar walls and viscoelastic
contacts (docs/dem.md has the equations, the integrator and its limits).

``contact`` turns materials into contact coefficients and a time step (plain
Python); ``kernels`` is the only package that imports Numba; ``scene`` holds a
scene as records and packs it into flat arrays; ``run`` drives the kernels.
"""
