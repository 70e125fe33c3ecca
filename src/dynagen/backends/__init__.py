"""The simulation backends, behind one table (:mod:`dynagen.backends.registry`).

Each backend is a runner module named in the table: :mod:`~dynagen.backends.cvodes` (``casadi`` and
``compiled``: CVODES on CasADi's virtual machine or on the loop compiled to C), :mod:`~dynagen.backends.rodas`
(dynagen's RODAS4 in C, its driver in ``csrc/``) and :mod:`~dynagen.backends.scipy_ivp` (``solve_ivp``). They
share the closed loop of :mod:`~dynagen.backends.loop` and return the results of
:mod:`~dynagen.backends.results`; :mod:`~dynagen.backends.compiled` builds and caches the C libraries.
"""
