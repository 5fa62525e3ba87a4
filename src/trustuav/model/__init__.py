"""The aircraft: its data file and parameters, trim, and linearisation.

- :mod:`.aircraft`: :class:`Aircraft`, :func:`load_aircraft` (the TOML file and its schema);
- :mod:`.trim`: :func:`trim`, level, climbing and descending flight (an :class:`OperatingPoint`);
- :mod:`.linearize`: :func:`linearize`, A and B by automatic differentiation;
- :mod:`.paper_data`: the paper's printed numbers, reference point and initial condition.
"""
