"""Unit conversions, used only at the edges (file loading and display). Inside: SI."""

import math

BAR_TO_PA = 1.0e5
CC_TO_M3 = 1.0e-6
KMH_TO_MPS = 1.0 / 3.6
RPM_TO_RADPS = 2.0 * math.pi / 60.0
KW_TO_W = 1.0e3
L_TO_M3 = 1.0e-3


def cc_per_rev_to_m3_per_rad(displacement_cc):
    """Displacement per revolution [cc] to displacement per radian [m^3/rad].

    >>> round(cc_per_rev_to_m3_per_rad(75.0) * 1e6, 4)   # the paper's 75 cc unit [cm^3/rad]
    11.9366
    """
    return displacement_cc * CC_TO_M3 / (2.0 * math.pi)
