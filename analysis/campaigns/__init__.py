"""The campaigns room: many cases, each a ``verify`` process. ``campaign`` (running and resuming the cases),
``summary`` (summary.h5 and its figures). Imports only the shared ``analysis.records``."""
