"""Studies apart from the estimators, as PySINDy keeps its ``utils/odes.py``.

- `taylorid.studies.systems`: reference systems (the paper's flexible-joint
  robot, Duffing, ...) that simulate data with known Taylor coefficients;
- `taylorid.studies.paper`: the paper's sample-selection study and the noise study;
- `taylorid.studies.demo`: what ``taylorid demo`` runs;
- `taylorid.studies.datasets`, `taylorid.studies.benchmarks`,
  `taylorid.studies.peers`: the real measured benchmarks, their protocols, and
  the peer libraries run on the same protocol.
"""
