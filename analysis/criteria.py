"""The acceptance criteria and measurement conventions of the suite, in one place.

Verdicts (:mod:`analysis.compare`): agree when |DEM − theory| ≤ t σ_DEM + ``MODEL_TOLERANCE`` |theory|,
t the two-sided Student factor at ``CONFIDENCE`` for the blocks' degrees of freedom; a profile agrees when
≥ ``PROFILE_FRACTION`` of its independent flowing-layer points (one per kernel support) do; the
depth-averaged momentum balance when its residual is within t σ + ``MOMENTUM_TOLERANCE`` of the weight.
The cost study (:mod:`analysis.cost`) accepts a setting whose headline numbers move by at most
``COST_TOLERANCE`` (relative), resolved at ``SIGMAS`` σ.

Conventions of the DEM measurement: the free surface is where ν = ``SURFACE_NU``; the bed y₀ is the
highest point below it where u = ``CREEP_FRACTION`` × the surface velocity.
"""
SIGMAS = 2.0
#: two-sided confidence of a verdict's statistical interval (Student t with the blocks' degrees of freedom)
CONFIDENCE = 0.95
MODEL_TOLERANCE = 0.15
PROFILE_FRACTION = 0.8
MOMENTUM_TOLERANCE = 0.05
COST_TOLERANCE = 0.03
CREEP_FRACTION = 0.01
SURFACE_NU = 0.1
