"""The names a client resolves: the node's default fully qualified name."""

DEFAULT_TARGET = '/randvib'
"""Fully qualified name of a node started with the default name and no namespace: the one a
client or a tool talks to unless told otherwise."""
