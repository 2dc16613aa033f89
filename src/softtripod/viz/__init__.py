"""Figures of runs and of the tripod (matplotlib, headless) and mesh export for ParaView.

- :mod:`~softtripod.viz.timeplots`: time plots of a closed-loop run (position, error, inputs, d_hat);
- :mod:`~softtripod.viz.paper_figures`: the paper's Figs. 4-9 redrawn from simulated runs;
- :mod:`~softtripod.viz.render`: pictures and animations of the deformed FEM tripod;
- :mod:`~softtripod.viz.export`: the deformed mesh as a ``.vtu`` file.

The modules are imported on first use (``softtripod.viz.render``), so that importing one does not
load the others' dependencies.
"""

import importlib

__all__ = ["timeplots", "paper_figures", "render", "export"]


def __getattr__(name):
    if name in __all__:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
