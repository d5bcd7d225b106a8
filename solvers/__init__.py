"""Backends of mssbcr. Each subpackage registers its methods through the ``mssbcr.solvers`` entry points
(see ``pyproject.toml``); :mod:`mssbcr` never imports this package directly."""
