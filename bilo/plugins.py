"""Find backends, optimizers and extra sub-commands by name through package entry points.

Groups:
- ``bilo.backends``: a callable ``create(request: BackendRequest) -> Backend``;
- ``bilo.optimizers``: a callable ``create(request: OptimizerRequest) -> Optimizer``;
- ``bilo.commands``: a `bilo.command.Command` (or a zero-argument callable returning one).

This is how the command line reaches the simulation without bilo/ importing sim/, and how a lab
adds its own rig: a package of its own that declares an entry point in ``bilo.backends``.
"""

from importlib.metadata import EntryPoint, entry_points
from typing import Any

from bilo.errors import ConfigError

BACKENDS = "bilo.backends"
OPTIMIZERS = "bilo.optimizers"
COMMANDS = "bilo.commands"


def available(group: str) -> list[str]:
    """Names registered in `group`, sorted."""
    return sorted({ep.name for ep in entry_points(group=group)})


def load(group: str, name: str) -> Any:
    """Load the object registered as `name` in `group`; `ConfigError` lists the choices."""
    matches: list[EntryPoint] = [ep for ep in entry_points(group=group) if ep.name == name]
    if not matches:
        kind = group.rsplit(".", 1)[-1].rstrip("s")
        choices = ", ".join(available(group)) or "none installed"
        raise ConfigError(f"unknown {kind} {name!r} (choose from: {choices})")
    return matches[0].load()
