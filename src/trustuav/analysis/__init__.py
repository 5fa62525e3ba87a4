"""What a controller does on the nonlinear model, and whether a switch between two is trustable.

- :mod:`.simulate`: :func:`simulate`, flights with switches (a :class:`Trajectory`);
- :mod:`.equilibria`: :func:`auxiliary_equilibrium`, the FCM each controller flies (eq. 10);
- :mod:`.monitor`: the error matrix, σmax(E), Bauer–Fike and Krasovskii (eqs. 11-18);
- :mod:`.trust`: the criterion (eqs. 19-20) and the verification of a switch;
- :mod:`.figures`: pictures of trajectories and monitors (they take results, never compute).
"""
