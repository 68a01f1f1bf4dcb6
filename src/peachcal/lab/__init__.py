"""The lab stage: creep and shear-box test files read into SI records, fitted with
standard errors, and diagnosed (which effect a residual points to).

``records`` and ``load`` read files; ``catalogue`` holds one record per creep element,
extra term, chain and effect, which the others walk; ``creep`` and ``superposition`` are
the creep laws; ``fit`` fits them (lmfit, statsmodels); ``diagnose`` traces a structured
residual to an effect of the catalogue; ``documents`` turns fits into the creep and
friction sections of params.yaml; ``synthetic`` makes seeded test data of known truth
and ``detection`` measures the diagnosis on it.
"""
