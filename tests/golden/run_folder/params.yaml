creep:
  model: kv
  parameters:
    k:
      value: 1032.7572920124862
      stderr: 92.20479456520876
      unit: N/m
    b:
      value: 38316.62882482111
      stderr: 3420.6681808617054
      unit: N s/m
    t_rel:
      value: 37.101424516348764
      stderr: 0.0019937589956289807
      unit: s
  parameters_are: population mean of 5 specimens; stderr = sd / sqrt(n)
  statistics:
    rmse: 1.9952403900280403e-06
    r2: 0.9999867753894268
    aic: -393854.2966412376
    bic: -393794.2296327832
    n: 15005
    n_specimens: 5
  diagnosis:
    structured: false
    structured_specimens: []
    effects: {}
    indistinguishable_with:
    - effects:
      - nonlinear-stiffness
      separate_by: a second load level (three specimens or more, at loads at least 5 % apart)
      loads_N:
      - 2.5
      - 2.5
      - 2.5
      - 2.5
      - 2.5
  population:
    n_specimens: 5
    parameters:
      k:
        mean: 1032.7572920124862
        sd: 206.17618849920996
        cv: 0.19963663301514337
        unit: N/m
      b:
        mean: 38316.62882482111
        sd: 7648.846580877319
        cv: 0.19962211748447128
        unit: N s/m
      t_rel:
        mean: 37.101424516348764
        sd: 0.004458180644978107
        cv: 0.00012016198038470483
        unit: s
    correlation:
      k:
        k: 0.9999999999999999
        b: 0.9999998459468078
        t_rel: -0.1875175225187126
      b:
        k: 0.9999998459468079
        b: 1.0
        t_rel: -0.18697539821281778
      t_rel:
        k: -0.18751752251871256
        b: -0.18697539821281778
        t_rel: 1.0
  specimens:
  - sample_id: synthetic
    model: kv
    parameters:
      k:
        value: 1333.77016862183
        stderr: 0.035203812924599655
        unit: N/m
      b:
        value: 49483.75733742307
        stderr: 6.038385480820716
        unit: N s/m
      t_rel:
        value: 37.10066284399965
        stderr: 0.005026902112899017
        unit: s
    correlations:
      k,b: -0.4301877808434309
    statistics:
      rmse: 1.987886284419911e-06
      r2: 0.9999758967219446
      aic: -78792.88879147643
      bic: -78780.87538978555
      n: 3001
      n_varied: 2
      noise:
        model: white
        phi: 0.0
        tau_s: null
        sigma: 1.987886284419911e-06
        p_value: 1.0
        stderr: ols
    converged: true
    load:
      force_N: 2.5
      step: true
      duration_s: 300.0
    specimen:
      height_m: 0.012
      diameter_m: 0.01
    diagnosis:
      structured: false
      residual_tests:
        runs_p: 0.8614126476317037
        ljung_box_p: 0.6401980708920161
    provenance:
      peachcal_version: 0.1.0
      timestamp: '2026-12-24T02:07:31+00:00'
      model: kv
      file: synthetic.csv
      sha256: synthetic
    moduli:
      E:
        value: 203785.07067328802
        stderr: 5.378746408927093
        unit: Pa
      eta:
        value: 7560561.199690299
        stderr: 922.5973416642702
        unit: Pa s
  - sample_id: synthetic
    model: kv
    parameters:
      k:
        value: 768.248668008294
        stderr: 0.011690891644315
        unit: N/m
      b:
        value: 28506.469839050642
        stderr: 2.005365806575778
        unit: N s/m
      t_rel:
        value: 37.105784918514026
        stderr: 0.002898416043629551
        unit: s
    correlations:
      k,b: -0.43023008481464897
    statistics:
      rmse: 1.989678897789786e-06
      r2: 0.9999919898714633
      aic: -78787.47881543252
      bic: -78775.46541374164
      n: 3001
      n_varied: 2
      noise:
        model: white
        phi: 0.0
        tau_s: null
        sigma: 1.989678897789786e-06
        p_value: 1.0
        stderr: ols
    converged: true
    load:
      force_N: 2.5
      step: true
      duration_s: 300.0
    specimen:
      height_m: 0.012
      diameter_m: 0.01
    diagnosis:
      structured: false
      residual_tests:
        runs_p: 0.7017816986754197
        ljung_box_p: 0.3944376352505499
    provenance:
      peachcal_version: 0.1.0
      timestamp: '2026-12-24T02:07:31+00:00'
      model: kv
      file: synthetic.csv
      sha256: synthetic
    moduli:
      E:
        value: 117379.75011579305
        stderr: 1.7862366665706901
        unit: Pa
      eta:
        value: 4355467.761585538
        stderr: 306.3973255910407
        unit: Pa s
  - sample_id: synthetic
    model: kv
    parameters:
      k:
        value: 1097.7242824136058
        stderr: 0.024023664845782267
        unit: N/m
      b:
        value: 40731.64726582136
        stderr: 4.120828274844075
        unit: N s/m
      t_rel:
        value: 37.10553544125236
        stderr: 0.004168307704759009
        unit: s
    correlations:
      k,b: -0.4302280453922036
    statistics:
      rmse: 2.0025943366144846e-06
      r2: 0.9999834317899445
      aic: -78748.64443225766
      bic: -78736.63103056677
      n: 3001
      n_varied: 2
      noise:
        model: white
        phi: 0.0
        tau_s: null
        sigma: 2.002594336614485e-06
        p_value: 1.0
        stderr: ols
    converged: true
    load:
      force_N: 2.5
      step: true
      duration_s: 300.0
    specimen:
      height_m: 0.012
      diameter_m: 0.01
    diagnosis:
      structured: false
      residual_tests:
        runs_p: 0.7236694250969535
        ljung_box_p: 0.8549613436539713
    provenance:
      peachcal_version: 0.1.0
      timestamp: '2026-12-24T02:07:31+00:00'
      model: kv
      file: synthetic.csv
      sha256: synthetic
    moduli:
      E:
        value: 167719.91587020393
        stderr: 3.670545610933674
        unit: Pa
      eta:
        value: 6223337.282525715
        stderr: 629.6161819913108
        unit: Pa s
  - sample_id: synthetic
    model: kv
    parameters:
      k:
        value: 975.2392543238834
        stderr: 0.019029535180243827
        unit: N/m
      b:
        value: 36176.49231885419
        stderr: 3.2639452568443263
        unit: N s/m
      t_rel:
        value: 37.09499198115721
        stderr: 0.0037160628737067923
        unit: s
    correlations:
      k,b: -0.43014093197295267
    statistics:
      rmse: 2.0100052081322876e-06
      r2: 0.9999868242457955
      aic: -78726.4742152059
      bic: -78714.46081351502
      n: 3001
      n_varied: 2
      noise:
        model: white
        phi: 0.015277027057425561
        tau_s: 0.023915405975539327
        sigma: 2.0100052081322876e-06
        p_value: 0.20126761485448103
        stderr: ols
    converged: true
    load:
      force_N: 2.5
      step: true
      duration_s: 300.0
    specimen:
      height_m: 0.012
      diameter_m: 0.01
    diagnosis:
      structured: false
      residual_tests:
        runs_p: 0.31613497201448526
        ljung_box_p: 0.4523694831576993
    provenance:
      peachcal_version: 0.1.0
      timestamp: '2026-12-24T02:07:31+00:00'
      model: kv
      file: synthetic.csv
      sha256: synthetic
    moduli:
      E:
        value: 149005.58210198412
        stderr: 2.90749880512985
        unit: Pa
      eta:
        value: 5527360.873220762
        stderr: 498.6941007437957
        unit: Pa s
  - sample_id: synthetic
    model: kv
    parameters:
      k:
        value: 988.8040866948176
        stderr: 0.019329349352000036
        unit: N/m
      b:
        value: 36684.77736295631
        stderr: 3.315483495367557
        unit: N s/m
      t_rel:
        value: 37.1001473968206
        stderr: 0.0037230285769448658
        unit: s
    correlations:
      k,b: -0.43018352400885723
    statistics:
      rmse: 1.9859259956358226e-06
      r2: 0.9999867778982757
      aic: -78798.8103868651
      bic: -78786.79698517421
      n: 3001
      n_varied: 2
      noise:
        model: white
        phi: 0.0
        tau_s: null
        sigma: 1.9859259956358226e-06
        p_value: 1.0
        stderr: ols
    converged: true
    load:
      force_N: 2.5
      step: true
      duration_s: 300.0
    specimen:
      height_m: 0.012
      diameter_m: 0.01
    diagnosis:
      structured: false
      residual_tests:
        runs_p: 0.620794659962666
        ljung_box_p: 0.5936603381887322
    provenance:
      peachcal_version: 0.1.0
      timestamp: '2026-12-24T02:07:31+00:00'
      model: kv
      file: synthetic.csv
      sha256: synthetic
    moduli:
      E:
        value: 151078.13582106936
        stderr: 2.953307036276093
        unit: Pa
      eta:
        value: 5605021.107398556
        stderr: 506.5685635462482
        unit: Pa s
  provenance:
    peachcal_version: 0.1.0
    timestamp: '2026-12-24T02:07:31+00:00'
    model: kv
    files:
    - file: synthetic.csv
      sha256: synthetic
    - file: synthetic.csv
      sha256: synthetic
    - file: synthetic.csv
      sha256: synthetic
    - file: synthetic.csv
      sha256: synthetic
    - file: synthetic.csv
      sha256: synthetic
fruit:
  density:
    value: 1032.0
    stderr: null
    unit: kg/m^3
dem:
  model: kv
  representation: one sphere of the specimen's volume and the fruit's density between a fixed rigid base
    and a rigid loaded platen (two contacts in series, gravity off); displacement = platen travel
  kn:
    value: 2065.5145841214835
    stderr: 184.409589139034
    unit: N/m
  cn:
    value: 76643.58567938658
    stderr: 6842.258383409583
    unit: N s/m
  correlations:
    kn:
      cn: 0.9999998459468078
    cn:
      kn: 0.9999998459468079
  mu:
    value: 0.512
    stderr: null
    unit: '1'
    source: 'assumption: the paper''s peach friction (no friction fit in params)'
  ks:
    value: 0.0
    stderr: null
    unit: N/m
    source: 'assumption: the paper gives no tangential terms; YADE''s ViscElMat with kn, cn only has none
      (zero shear force)'
  cs:
    value: 0.0
    stderr: null
    unit: N s/m
    source: 'assumption: the paper gives no tangential terms; YADE''s ViscElMat with kn, cn only has none
      (zero shear force)'
  dt:
    value: 0.01
    stderr: null
    unit: s
    source: step of the calibration runs; each scene picks its own automatic step
  density:
    value: 1032.0
    stderr: null
    unit: kg/m^3
calibration:
  iterations: 7
  dem_runs: 23
  rmse_rel_initial: 0.90394577657126
  rmse_rel: 1.4355730044457922e-10
  target_rmse_rel: 0.005
  converged: true
  initial:
    kn:
      value: 1032.7572920124862
      unit: N/m
    cn:
      value: 38316.62882482111
      unit: N s/m
  specimen:
    force_N: 2.5
    duration_s: 300.0
    height_m: 0.012
    diameter_m: 0.01
    sphere_radius_m: 0.006082201995573402
  wall_time_s: 32.3691654979998
  provenance:
    peachcal_version: 0.1.0
    timestamp: '2026-12-24T02:08:04+00:00'
    model: kv
