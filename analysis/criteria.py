"""The acceptance criteria and measurement conventions of the suite, in one place.

Verdicts (:mod:`analysis.compare`): agree when the DEM's interval and the theory's band overlap,
|DEM − theory| ≤ t σ_DEM + ``THEORY_Z`` σ_theory, t the two-sided Student factor at ``CONFIDENCE`` for the
blocks' degrees of freedom and σ_theory propagated from the theory's inputs; a profile agrees when ≥
``PROFILE_FRACTION`` of its independent flowing-layer points (one per kernel support) do; the
depth-averaged momentum balance (a check of the bookkeeping, not of the theory) when its residual is
within t σ + ``MOMENTUM_TOLERANCE`` of the weight.
The cost study (:mod:`analysis.cost`) accepts a setting whose headline numbers move by at most
``COST_TOLERANCE`` (relative), resolved at ``SIGMAS`` σ.

Conventions of the DEM measurement: the free surface is where ν = ``SURFACE_NU``; the bed y₀ is the
highest point below it where u = ``CREEP_FRACTION`` × the surface velocity; α is also read at the beds of
``BED_FRACTIONS`` and at the bed where the shear rate falls to ``SHEAR_BED_FRACTION`` of its largest value
below the surface: the theory solved at the (α, μ_w) of the extreme beds, against the DEM measured from
them, gives the band's bed-definition term (:func:`analysis.compare.bed_definition_term`).
"""
SIGMAS = 2.0
#: two-sided confidence of a verdict's statistical interval (Student t with the blocks' degrees of freedom)
CONFIDENCE = 0.95
PROFILE_FRACTION = 0.8
MOMENTUM_TOLERANCE = 0.05
COST_TOLERANCE = 0.03
CREEP_FRACTION = 0.01
#: the other creep-bed definitions (u = fraction × u_surface) whose spread of (α, μ_w) is the band's
#: bed-definition term; the theory's bed is where rate-independent rigidity sets in, so only creep levels
#: (at 0.1 u_surface the layer still shears at the dense layer's rate)
BED_FRACTIONS = (0.001, 0.01)
#: the shear-rate bed definition: du/dy = this fraction of its largest value below the free surface
SHEAR_BED_FRACTION = 0.01
#: two-sided normal factor of a theory band at CONFIDENCE
THEORY_Z = 1.959963984540054
SURFACE_NU = 0.1
#: the widest acceptance window (relative to the theory) at which a verdict may say agree, unless a scene
#: sets numerics.resolution_target (:mod:`analysis.resolution`)
DEFAULT_RESOLUTION_TARGET = 0.10
