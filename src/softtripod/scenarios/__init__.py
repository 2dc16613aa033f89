"""The scenario, robot and manifest files shipped with the package.

``paper/`` holds the reproduction of the paper's Section VII (``paper/reproduce.toml``, the
manifest, and one scenario per experiment), ``examples/`` small scenarios on the nominal plant,
``robot/`` the robot configurations of ``softtripod robot`` (the kit and the MegaPi). They are
package data, found with :mod:`importlib.resources`, so they are there after ``pip install`` as
in a checkout::

    import softtripod as st
    scenario = st.load_scenario(st.scenarios.path("examples/step_y.toml"))

The command line takes these names too where it takes a file (``softtripod simulate
examples/step_y.toml``): a file of that name in the current directory comes first.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

from ..errors import ConfigError

__all__ = ["ROOT", "path", "names", "resolve"]

#: The folder of the shipped files (a real directory: pip installs packages unzipped).
ROOT = Path(str(resources.files(__name__)))


def names() -> list[str]:
    """Every shipped file, as ``"folder/name.toml"`` (sorted)."""
    return sorted(p.relative_to(ROOT).as_posix() for p in ROOT.glob("*/*.toml"))


def path(name: str) -> Path:
    """The path of a shipped file.

    Parameters
    ----------
    name : str
        ``"folder/name.toml"`` as listed by :func:`names` (the ``.toml`` may be left out), e.g.
        ``"examples/step_y.toml"``, ``"paper/reproduce.toml"``, ``"robot/kit.toml"``.

    Raises
    ------
    ConfigError
        No shipped file has that name (the message lists them).
    """
    relative = name if name.endswith(".toml") else f"{name}.toml"
    if relative not in names():
        raise ConfigError(f"no shipped scenario {name!r}; shipped: {', '.join(names())}")
    return ROOT / relative


def resolve(file: str | Path) -> Path:
    """A file given by a user: itself when it exists, else the shipped file of that name.

    Parameters
    ----------
    file : str or Path
        A path, or a name of :func:`names` (``"examples/step_y.toml"``).

    Returns
    -------
    Path
        ``file`` unchanged when it exists or names no shipped file (the caller's reader then
        reports the missing file), else the shipped file.
    """
    given = Path(file)
    if given.exists() or given.is_absolute():
        return given
    relative = given.as_posix()
    relative = relative if relative.endswith(".toml") else f"{relative}.toml"
    return ROOT / relative if relative in names() else given
