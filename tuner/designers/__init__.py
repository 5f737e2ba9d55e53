"""Designers: one module per method, each returning a :class:`tuner.spec.design.Design` record."""
