"""Frequency-domain numbers, numpy only: grids and vectorised responses of plant families."""
