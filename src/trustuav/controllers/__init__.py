"""State-feedback controllers for one linear model: ``u = u_ref − G (x − x_ref)``.

- :mod:`.controller`: :class:`Controller` (gain, model, poles, κ, Bauer-Fike radius) and
  :func:`controller_arg`;
- :mod:`.poles`: :func:`parse_poles`, :func:`format_pole` and the checks a pole set must pass;
- :mod:`.methods`: the design methods :func:`given`, :func:`lfc`, :func:`lfc_family`,
  :func:`robust`, :func:`lqr`, and :func:`design` dispatching by name;
- :mod:`.files`: controller files (:func:`load_controllers`, :func:`save_controllers`),
  :func:`paper_controllers` and the shipped library's :func:`library_path`.

From the ground up: ``poles`` ← ``controller`` ← ``methods`` ← ``files``.
"""
