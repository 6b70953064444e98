"""The application layer: the ``surfaceflow`` command line (:mod:`app.cli`), on top of every stage.

Nothing below imports it; ``python -m app`` is the same as the ``surfaceflow`` command.
"""
