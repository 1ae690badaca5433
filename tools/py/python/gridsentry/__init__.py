"""gridsentry: the L2RPN simulator of the gridsentry crate, from Python.

``Env(config)`` is one environment, ``VecEnv(config, n, seed=0, threads=1)`` n of them stepped
together with auto-reset (on a pool of ``threads`` threads when > 1), ``AdversaryEnv(config)`` the learned adversary's environment (protagonist embedded
as an ONNX model), ``Advisor(config, dataset=, agent=, guard=)`` the daemon's decision code
(``decide(telemetry)`` gives its recommendation; it does not pickle), ``attack_windows(schedule,
horizon, attack_duration=None)`` the (start step, duration) of the attacks a schedule makes. The environments take a plain config dict (see README.md) and pickle as that config, so they can be
rebuilt inside Ray actors or subprocesses. ``gridsentry.gym`` (needs gymnasium) wraps them as
gymnasium environments; it is imported only on demand.
"""

from gridsentry._native import (  # noqa: F401
    DEFAULT_ATTACK_LINES,
    GRID2OP_OPPONENT_LINES,
    DEFAULT_DATASET,
    OBS_VERSION,
    AdversaryEnv,
    Advisor,
    Env,
    VecEnv,
    __version__,
    attack_windows,
)

__all__ = ["Env", "VecEnv", "AdversaryEnv", "Advisor", "DEFAULT_ATTACK_LINES", "GRID2OP_OPPONENT_LINES", "DEFAULT_DATASET", "OBS_VERSION", "__version__",
           "attack_windows"]


def __getattr__(name):
    # `gridsentry.gym` without importing gymnasium at package import time.
    if name == "gym":
        import importlib

        return importlib.import_module("gridsentry.gym")
    raise AttributeError(f"module 'gridsentry' has no attribute {name!r}")
