# SPDX-License-Identifier: GPL-3.0-or-later
"""The one exception type the Blender layer raises for input it refuses."""


class DMError(Exception):
    """A refusal or failure with a one-line message fit for a user (the scene is unchanged)."""
