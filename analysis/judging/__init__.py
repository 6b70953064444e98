"""The judging room: the DEM's numbers against the theory's. ``theory_numbers`` and ``prediction`` (the
theory's numbers and band), ``propagation`` (the band's rule), ``statistics`` (Student's factor, the weighted
fit), ``resolution``, ``joint``, ``ladder`` and ``compare`` (report.json's verdicts).
Imports the profiles and particles rooms."""
