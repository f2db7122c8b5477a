"""twolink_mj: a MuJoCo testbed for model predictive control of a two-link arm.

Reproduces Guechi, Bouzoualegh, Messikh, Blažič, "Model predictive control of a two-link robot
arm" (IC_ASET 2018) and goes past it. The pipeline, one layer per folder, each importing only
the ones before it: ``plant`` (MJCF, nominal parameters, dynamics) -> ``control`` (the
controller protocol and the controllers) -> ``sim`` (closed loop, trajectory, metrics) ->
``runs`` (config, run folder) -> ``viz`` (recording, video) -> ``experiments`` (compare, paper)
-> ``cli``.
"""

__version__ = "0.1.0"

from twolink_mj.viz.gl_backend import prepare_environment as _prepare_gl

# MuJoCo reads MUJOCO_GL once, when mujoco is first imported: choose EGL when headless first.
_prepare_gl()
