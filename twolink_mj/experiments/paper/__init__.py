"""Reproducing Guechi et al. (IC_ASET 2018): Table I, Figs. 4-9 and an errata report.

The pipeline, one module per step:

* :mod:`~.table1`: the published Table I (package data) and ours beside it;
* :mod:`~.horizon`: the double root of eq. 21 and where the printed ρ come from;
* :mod:`~.settling`: which settling-time definition reproduces the column;
* :mod:`~.coriolis`: the printed C vector on a maneuver that can tell it apart;
* :mod:`~.figures`: the data of Figs. 4-9, then the drawing;
* :mod:`~.errata`: ``errata.md`` from this run's numbers;
* :mod:`~.reproduce`: runs it all and writes the output folder.
"""
