"""A module imported on first use of one of its attributes.

Planning touches no simulator: `wl-plan` and the TO load the robot, the terrains and the
scenarios, whose modules also build MuJoCo geometry. Importing MuJoCo (with its bundled GLFW)
was about 0.45 s of a cold `wl-plan` process of 1-2 s on this machine (`import planners.cli`:
0.93 s, the same imports without MuJoCo 0.47 s). The modules that use MuJoCo only inside
functions import `mujoco` from here (a `LazyModule`), so only code that builds or runs a model
imports it.
"""

from __future__ import annotations

import importlib
from types import ModuleType


class LazyModule:
    """Stands for the module `name`: the first attribute read imports it (`importlib`), later
    reads go to the imported module."""

    def __init__(self, name: str):
        self._name = name
        self._module: ModuleType | None = None

    def __getattr__(self, attr: str):
        module = self.__dict__.get("_module")
        if module is None:
            module = importlib.import_module(self.__dict__["_name"])
            self.__dict__["_module"] = module
        return getattr(module, attr)

    def __repr__(self) -> str:
        state = "imported" if self.__dict__.get("_module") is not None else "not yet imported"
        return f"<LazyModule {self._name!r}, {state}>"


mujoco = LazyModule("mujoco")
"""MuJoCo, imported on first use (for the modules a planner loads: terrains, the robot's builder
and index maps)."""
