# The box test of Pinto & Ferraz (2018) as a DEM scene.
# Units are in the key names; every value the paper does not give is under
# `assumptions` with the reason for the choice. Read by `peachcal simulate-box`.
scene: pinto2018
source: Pinto EM, Ferraz ACO (2018) Engenharia Agricola 38(3):434-442, Figures 1-2 and Material and Methods

box:
  # the paper: a wooden box, 24 fruits in two symmetric layers of 12
  layout: {columns: 3, rows: 4, layers: 2}
  wall: {kn_N_m: 9840.0, cn_N_s_m: 0.0, mu: 0.837, density_kg_m3: 514.18}

fruit:
  diameter_mean_m: 0.05911      # the paper: mean of 45 peaches, CV 3 %
  diameter_cv: 0.03
  diameters: sampled             # fixed | sampled (normal, mean and CV above, seeded)
  material: per-fruit             # single | per-fruit (sampled from the creep population)

excitation:
  kind: sine                    # sine | trace (trace_csv: time_s, accel_m_s2)
  frequency_Hz: 12.0            # the paper
  amplitude_m: 0.001            # the paper: 1 mm, vertical
  trace_csv: null

run:
  settle_s: 300.0
  snapshots_s: [3600.0, 5400.0, 7200.0]   # t60, t90, t120 of the paper
  checkpoint_every_s: 1.0

assumptions:
  box_inner_size: >-
    not given; the box fits the layout: columns x rows cells as wide as the largest
    fruit plus 0.5 % clearance, each fruit centred in its cell, so that a fruit
    touches the ones above and below it but not its neighbours or the side walls
    (a column confined this closely stays aligned; touching neighbours would carry
    no load and only make the contact problem indeterminate)
  arrangement: >-
    Figure 1 read as columns: each upper fruit sits on the lower fruit below it
    (PCT2 and PCT3 are the two sides of that contact, PCT1 the lower fruit on the
    box bottom); rows and columns are numbered as in Figure 2, 1-12 row by row
  box_motion: >-
    the box is rigid and fixed to the table, so all five walls (bottom and four
    sides; no lid) move with the excitation
  tangential_terms: >-
    not given; ks = cs = 0 as the dem section of params.yaml says (YADE's ViscElMat
    with kn and cn only): no shear force, so friction plays no part
  density: >-
    the printed 132 kg/m^3 is implausible for fruit (whole peaches are ~1000);
    the fruit density of params.yaml is used (measured with the creep specimens)
  deformation_share: >-
    a contact's overlap is split between its two bodies in proportion to their
    compliances 1/kn (series springs): the fruit's share is its deformation; the
    wood takes 1044/(1044+9840) = 9.6 % of the bottom overlap
  settling: >-
    the fruits are placed touching and settle under gravity without vibration
    for settle_s (about 8 retardation times: the KV overlaps are then within
    0.1 % of their static values) before the vibration starts; snapshot times
    count from the start of the vibration
