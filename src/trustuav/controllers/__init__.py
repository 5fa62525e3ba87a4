"""State-feedback controllers for one linear model: ``u = u_ref − G (x − x_ref)``.

- :mod:`.design`: :class:`Controller`, pole parsing, the design methods (:func:`lfc`,
  :func:`lfc_family`, :func:`robust`, :func:`lqr`, :func:`given`) and controller files.
"""
