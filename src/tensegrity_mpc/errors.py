"""Errors a user can cause and fix: the CLI prints them as one line, without a traceback."""

from __future__ import annotations


class UserError(Exception):
    """A problem with the user's input (a file, an argument, a name): one clear line."""
