r"""Friction laws for the shear box.

``coulomb``: :math:`F = \mu N` (eq. 1 of Pinto & Ferraz 2018), through the origin.
``offset``: :math:`F = c + \mu N`; ``c`` [N] is apparatus friction or adhesion.
"""

__all__ = ["FRICTION_MODELS", "coulomb", "coulomb_offset"]


def coulomb(normal, mu=0.512):
    """Shear force [N] for normal force ``normal`` [N]."""
    return mu * normal


def coulomb_offset(normal, mu=0.512, offset=0.0):
    """Shear force [N] with a constant offset [N]."""
    return offset + mu * normal


FRICTION_MODELS = {"coulomb": coulomb, "offset": coulomb_offset}
