"""The acceptance criteria and measurement conventions of the suite, in one place.

Verdicts (:mod:`analysis.judging.compare`): agree when the DEM's interval and the theory's band overlap,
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
below the surface: the theory solved at the α of the extreme beds, against the DEM measured from them,
gives the band's bed-definition term (:func:`analysis.judging.measured.bed_definition_term`).

A height is ordered (a crystal or sliding layers rather than the theory's disordered fluid) where its
Steinhardt q₆ reaches ``ORDERED_Q6`` or its bed-normal layering Λ_y reaches ``ORDERED_LAYERING``
(:mod:`analysis.profiles.order`).

The DEM error of a number is its blocked standard error combined with ``REALISATION_SPREAD``, the scatter
between independent realisations that one run's time series cannot see (docs/decisions/0007).
"""
SIGMAS = 2.0
#: two-sided confidence of a verdict's statistical interval (Student t with the blocks' degrees of freedom)
CONFIDENCE = 0.95
PROFILE_FRACTION = 0.8
MOMENTUM_TOLERANCE = 0.05
COST_TOLERANCE = 0.03
CREEP_FRACTION = 0.01
#: the other creep-bed definitions (u = fraction × u_surface) whose spread of α is the band's
#: bed-definition term; the theory's bed is where rate-independent rigidity sets in, so only creep levels
#: (at 0.1 u_surface the layer still shears at the dense layer's rate)
BED_FRACTIONS = (0.001, 0.01)
#: the shear-rate bed definition: du/dy = this fraction of its largest value below the free surface
SHEAR_BED_FRACTION = 0.01
#: two-sided normal factor of a theory band at CONFIDENCE
THEORY_Z = 1.959963984540054
SURFACE_NU = 0.1
#: the widest acceptance window (relative to the theory) at which a verdict may say agree, unless a scene
#: sets numerics.resolution_target (:mod:`analysis.judging.resolution`)
DEFAULT_RESOLUTION_TARGET = 0.10
#: the standard deviation between independent realisations (seeds) of a DEM number beyond its blocked errors,
#: sqrt(s² − σ̄²) over the control's four replicas (docs/replicas/default): relative, 0.54–0.68 % for the
#: holdup, q, u_s and the depths; absolute for α (s/p at a bed whose height varies), 0.0050 (3 % of 0.166);
#: μ_w's stated error covers its spread. Applied to every scene, with the replicas' degrees of freedom,
#: until its own replicas measure it.
REALISATION_SPREAD = 0.0065
REALISATION_SPREAD_ALPHA = 0.0050
REALISATION_DOF = 3
#: q₆ of an ordered height: above the disordered control's 0.36–0.44 (neighbours within 1.4 d; the top of
#: that range where the pile thins), below HCP's 0.485 and FCC's 0.575
ORDERED_Q6 = 0.45
#: Λ_y of an ordered height: the centres' density oscillates by √0.1 ≈ 30 % of its mean across y (the control's
#: flowing layer: Λ_y ≤ 0.003; a plane of centres: 1)
ORDERED_LAYERING = 0.1
