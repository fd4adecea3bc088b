"""Exceptions whose message is meant for the user: one line, naming the file, key or frame."""


class InputError(ValueError):
    """Bad input (a recording, a frame, an argument); the message names what and why."""
