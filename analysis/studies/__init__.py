"""The studies room: what is learnt beyond the verdicts. ``closures`` (Table I), ``wall_law``,
``compensation``, ``calibration`` (of a campaign: its ``calibration_cases``, ``calibration_model``,
``calibration_fit``, ``calibration_report``), ``replicas`` (the realisation spread). Imports the rooms below
it: campaigns, judging, profiles, particles."""
