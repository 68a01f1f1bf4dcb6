# The box of Pinto & Ferraz (2018) on a truck instead of the sine table: ASTM D4169
# truck random vibration at assurance level II (data/profiles/README.md gives the
# source of every number), for a 2 h trip.
# Units are in the key names; every value the paper does not give is under
# `assumptions` with the reason for the choice. Read by `peachcal simulate-box`.
scene: truck-d4169-2-packed
source: Pinto EM, Ferraz ACO (2018) Engenharia Agricola 38(3):434-442, Figures 1-2 and Material and Methods

box:
  # the paper: a wooden box, 24 fruits in two symmetric layers of 12
  layout: {columns: 3, rows: 4, layers: 2}
  packing: packed               # columns | packed (fruits touch neighbours and walls)
  packed_overlap_share: 0.001   # cells 0.1 % narrower than the fruit (a snug fit)
  wall: {kn_N_m: 9840.0, cn_N_s_m: 0.0, mu: 0.837, density_kg_m3: 514.18}

fruit:
  diameter_mean_m: 0.05911      # the paper: mean of 45 peaches, CV 3 %
  diameter_cv: 0.03
  diameters: fixed              # fixed | sampled (normal, mean and CV above, seeded)
  material: single              # single | per-fruit (sampled from the creep population)
  ks_over_kn: 0.2857142857      # ks = 2/7 kn (assumptions: tangential_terms)
  cs_over_cn: 0.0               # no tangential dashpot (assumptions: tangential_terms)

excitation:
  kind: psd                     # sine | trace | psd
  profile: astm-d4169-truck-2   # ASTM D4169 truck, assurance level II (0.52 Grms)
  grms_g: null                  # null: the profile's own level
  kurtosis: 3.0                 # 3: Gaussian
  axes: [z]                     # vertical only; [x, y, z] with axis_scales for all three
  seed: null                    # null: the run's --seed

damage:
  bruise_model: {kind: energy-linear, a_mm3: 0.0, b_mm3_J: 100000.0,
                 threshold_J: 0.0001, source: test coefficients}
run:
  settle_s: 300.0
  snapshots_s: [3600.0, 5400.0, 7200.0]   # t60, t90, t120 of the paper
  checkpoint_every_s: 1.0
  dt_s: 0.0009765625            # one step per excitation sample (assumptions: time_step)

assumptions:
  box_inner_size: >-
    not given; packed: the box fits the layout exactly, columns x rows cells as wide
    as the fruit, so that each fruit touches its neighbours, the side walls and the
    fruits above and below (as fruit packed in a commercial tray or box does)
  arrangement: >-
    Figure 1 read as columns: each upper fruit sits on the lower fruit below it
    (PCT2 and PCT3 are the two sides of that contact, PCT1 the lower fruit on the
    box bottom); rows and columns are numbered as in Figure 2, 1-12 row by row
  box_motion: >-
    the box is rigid and fixed to the truck bed, so all five walls (bottom and four
    sides; no lid) move with the excitation
  excitation: >-
    vertical random vibration of the truck bed, the ASTM D4169 truck profile at
    assurance level II before the 2016 revision (the revision keeps a spectrum of
    this kind but sets three new intensities: 0.40, 0.54 and 0.70 Grms); the
    paper's 24 fruits, packed
  tangential_terms: >-
    not measured; ks = 2/7 kn for every contact (fruit and wood) with Coulomb
    friction at the measured mu: a rolling sphere's tangential mode has the effective
    mass 2/7 m (I = 2/5 m r^2), so this ks gives it the normal mode's period, the
    usual choice when the tangential stiffness is unknown. No tangential dashpot
    (cs = 0, as in YADE ViscElMat scenes that give the normal damping only): the
    creep fit's cn scaled the same way (2/7 x 3.6e4 N s/m) would lock every
    sticking contact (0.1 mm/s under 1 N) and makes the velocity solve ~25x dearer
    (measured: 336 against 13 us per step, docs/dem.md); sliding dissipates the tangential
    motion instead. Packed fruit touch and rub, so friction now matters.
  packing: >-
    the cells are 0.1 % narrower than the fruit, so neighbours press lightly on each
    other (59 um, 0.03 N at the pair's kn, half the fruit's; 30 um on the side
    walls), as fruit packed to a box's size do;
    with no overlap at all the neighbours touch at zero force, where the contact
    states flip from step to step and a step costs 1.4x more (17.5 against 12.8 us,
    two velocity solves per step instead of one)
  time_step: >-
    one step per sample of the excitation (1/1024 s), so that the table moves as
    sampled; the scheme is stable at any step, and the tangential spring's
    oscillation (15 Hz) is resolved with 65 steps per period (the automatic step
    would resolve it with 200, at 5x the cost); the YADE cross-check of a packed
    box with friction and impacts is run at this step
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
