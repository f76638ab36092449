"""The syntax of a name with settings, ``NAME:KEY=VALUE[:KEY=VALUE ...]``, shared by the agents'
method names (``demp:M=4``, :class:`dpp.game.registry.MethodSpec`) and the cost-based observers' names
(``ms-minimal:beta=1``, :mod:`dpp.game.observers`).

Only the syntax lives here; what a name means (which settings it takes, their types) is the business
of the registry that knows the name.  A module of its own so that the agents' registry and the
observers' module share one parser without importing each other.
"""

from __future__ import annotations

from dpp.errors import DPPError

__all__ = ["UnknownMethodError", "SETTINGS_SEPARATOR", "split_settings"]

#: Separates a name from its settings, and the settings from each other.
SETTINGS_SEPARATOR = ":"


class UnknownMethodError(DPPError):
    """A planner, agent or observer name that is not known (or whose settings are not valid)."""


def split_settings(text: str) -> tuple[str, dict[str, str]]:
    """Split ``NAME:KEY=VALUE:...`` into ``(NAME, {KEY: VALUE})``, the values as written (stripped).

    Parameters
    ----------
    text : str
        The name with its settings.

    Returns
    -------
    (str, dict of str to str)
        The name and its settings in the order written.

    Raises
    ------
    UnknownMethodError
        An empty name, a setting without ``=``, an empty key or value, or a key given twice.

    Examples
    --------
    >>> split_settings("demp:M=4:beta=1e-3")
    ('demp', {'M': '4', 'beta': '1e-3'})
    >>> split_settings("am")
    ('am', {})
    """
    text = str(text).strip()
    name, *parts = text.split(SETTINGS_SEPARATOR)
    if not name:
        raise UnknownMethodError(f"method {text!r} has no name before {SETTINGS_SEPARATOR!r}; e.g. demp:M=4")
    pairs: dict[str, str] = {}
    for part in parts:
        key, eq, value = part.partition("=")
        if not eq or not key.strip() or not value.strip():
            raise UnknownMethodError(
                f"method {text!r}: setting {part!r} must be KEY=VALUE, e.g. {name}:M=4 (settings are separated "
                f"by {SETTINGS_SEPARATOR!r})"
            )
        if key.strip() in pairs:
            raise UnknownMethodError(f"method {text!r} gives {key.strip()!r} twice")
        pairs[key.strip()] = value.strip()
    return name, pairs
