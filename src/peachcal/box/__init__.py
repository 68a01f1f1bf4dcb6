"""The box stage: the paper's box of fruit on a vibrating table, and what it is compared
with.

``scene`` reads scene files; ``build`` makes the DEM scene and the fruit table;
``run`` integrates it into a ``result`` (box.result: the run in memory, and the one
writer of the run folder); ``frames`` and ``vtk`` give its VTK series; ``ensemble`` and
``sensitivity`` run many boxes on Dask; ``measured`` reads measured
deformations; ``observable`` says what a measurement sees; ``validate`` and
``scores`` give the paper's metrics; ``trace`` traces a residual to a box effect;
``flow`` adds and fits the flow dashpot; ``close_loop`` drives the loop;
``synthetic`` makes box measurements of known truth.
"""
