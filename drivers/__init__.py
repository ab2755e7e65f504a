"""Scanner drivers: the interface, its implementations and the registry that finds them.

A driver is chosen by name through the ``selscan.drivers`` entry-point group, so a third party
adds one from its own distribution without touching selscan.
"""
