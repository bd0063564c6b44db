"""The safety certificate's parts: motion bounds, pair clearances, the subdivision search.

:func:`casplan.check.trajectory_is_safe` is the entry point; :mod:`casplan.certify.motion` holds
the bound (and its proof), :mod:`casplan.certify.clearance` the pairs and their distance bounds,
:mod:`casplan.certify.search` the subdivision, :mod:`casplan.certify.fk` the batched FK.
"""
