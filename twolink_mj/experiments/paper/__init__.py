"""Reproducing Guechi et al. (IC_ASET 2018): Table I, Figs. 4-9 and an errata report.

The pipeline, one module per step:

* :mod:`~twolink_mj.experiments.paper.table1`: the published Table I (package data) and ours beside it;
* :mod:`~twolink_mj.experiments.paper.horizon`: the double root of eq. 21 and where the printed ρ come from;
* :mod:`~twolink_mj.experiments.paper.settling`: which settling-time definition reproduces the column;
* :mod:`~twolink_mj.experiments.paper.coriolis`: the printed C vector on a maneuver that can tell it apart;
* :mod:`~twolink_mj.experiments.paper.figures`: the data of Figs. 4-9, then the drawing;
* :mod:`~twolink_mj.experiments.paper.errata`: ``errata.md`` from this run's numbers;
* :mod:`~twolink_mj.experiments.paper.reproduce`: runs it all and writes the output folder.
"""
