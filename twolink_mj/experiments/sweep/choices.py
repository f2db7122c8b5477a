"""The sweep's named options and task sizes, as plain text and numbers.

Apart from :mod:`.executors` and :mod:`.runner`, which import the simulation (numpy, MuJoCo)
and pyarrow, so that ``twolink sweep --help`` lists and prints them without any of those.
"""

from __future__ import annotations

EXECUTORS = ("local", "processes", "dask")
# Samples per task: a batchable controller's task fills the batch engine; a scalar task stays
# short so that a pool keeps every worker busy and an interrupt loses little.
BATCH_SAMPLES = 250
SCALAR_SAMPLES = 4
