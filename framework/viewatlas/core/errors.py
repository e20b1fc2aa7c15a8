"""The errors viewatlas raises on purpose.

Every error a user can cause (a bad world file, an unknown plugin, a bad config value) is a
:class:`UserError`: the command line prints its message as one sentence and exits with
status 2, never with a traceback.
"""

from __future__ import annotations


class ViewatlasError(Exception):
    """Base class of every error viewatlas raises on purpose."""


class UserError(ViewatlasError):
    """A mistake in what the user gave: the message says what is wrong and where."""

    exit_status = 2


class ConfigError(UserError):
    """A configuration file or ``--set`` override is invalid."""


class WorldError(UserError):
    """A world file is missing, malformed or describes an impossible world."""


class PluginError(UserError):
    """A plugin could not be found, loaded, or started."""


class CommandError(UserError):
    """A robot command is outside the limits, or a command script is malformed."""


class LogError(UserError):
    """A recorded log (CARMEN, ROS bag) is missing, unreadable or malformed."""
