"""A PUMA 560 (6 DOF) from its standard Denavit-Hartenberg table: the textbook arm through the tree path.

Geometry and inertial values of the PUMA 560 model in Corke's Robotics Toolbox (``mdl_puma560``, after
Armstrong, Khatib and Burdick 1986, and Corke and Armstrong-Helouvry 1994), standard DH:

=====  =======  ========  ========  =====  ========================  ===================================
joint  a [m]    alpha     d [m]     m      c [m] (DH link frame)     Ixx, Iyy, Izz [kg m^2] about c
=====  =======  ========  ========  =====  ========================  ===================================
1      0        pi/2      0         4*     (0, 0, 0)                 0.175*, 0.35, 0.175*
2      0.4318   0         0         17.4   (-0.3638, 0.006, 0.2275)  0.13, 0.524, 0.539
3      0.0203   -pi/2     0.15005   4.8    (-0.0203, -0.0141, 0.07)  0.066, 0.078*, 0.0125
4      0        pi/2      0.4318    0.82   (0, 0.019, 0)             1.8e-3, 1.3e-3, 1.8e-3
5      0        -pi/2     0         0.34   (0, 0, 0)                 0.3e-3, 0.4e-3, 0.3e-3
6      0        0         0         0.09   (0, 0, 0.032)             0.15e-3, 0.15e-3, 0.04e-3
=====  =======  ========  ========  =====  ========================  ===================================

Starred values differ from the toolbox, which no rigid body could have: link 1 has mass 0 and
inertia (0, 0.35, 0) there, and link 3's Iyy = 0.086 breaks the triangle inequality (0.086 >
0.066 + 0.0125); dynagen refuses both (``tests/systems/test_arms.py``). Link 1 gets 4 kg on its
joint axis and the moments that make its inertia a thin disc about that axis, which change no joint
force (only its moment about the axis enters, as in the toolbox), and link 3's Iyy is lowered to
0.078, at the triangle bound.
"""

import math

from dynagen.authoring import TreeSystem
from dynagen.kinematic_tree import DHRow, Inertial, KinematicTree

HALF_PI = math.pi / 2

#: (a, alpha, d, theta offset) per joint, standard DH.
DH = ((0.0, HALF_PI, 0.0, 0.0), (0.4318, 0.0, 0.0, 0.0), (0.0203, -HALF_PI, 0.15005, 0.0),
      (0.0, HALF_PI, 0.4318, 0.0), (0.0, -HALF_PI, 0.0, 0.0), (0.0, 0.0, 0.0, 0.0))
MASS = (4.0, 17.4, 4.8, 0.82, 0.34, 0.09)
COM = ((0, 0, 0), (-0.3638, 0.006, 0.2275), (-0.0203, -0.0141, 0.07), (0, 0.019, 0), (0, 0, 0), (0, 0, 0.032))
INERTIA = ((0.175, 0.35, 0.175), (0.13, 0.524, 0.539), (0.066, 0.078, 0.0125), (1.8e-3, 1.3e-3, 1.8e-3),
           (0.3e-3, 0.4e-3, 0.3e-3), (0.15e-3, 0.15e-3, 0.04e-3))
#: Joint limits [rad] of the toolbox's model; speeds and torques from its data sheet values (rounded).
LIMITS = ((-2.7925, 2.7925), (-3.9270, 0.7854), (-0.7854, 3.9270), (-1.9199, 2.9671), (-1.7453, 1.7453),
          (-4.6426, 4.6426))


def tree() -> KinematicTree:
    """The PUMA 560's kinematic tree from its DH table."""
    rows = []
    for (a, alpha, d, theta), m, c, I, (lo, hi) in zip(DH, MASS, COM, INERTIA, LIMITS):
        inertial = Inertial(_f(m), tuple(_f(v) for v in c), (_f(0),) * 3,
                            (_f(I[0]), _f(0), _f(0), _f(I[1]), _f(0), _f(I[2])))
        rows.append(DHRow(a, alpha, d, theta, inertial=inertial, lower=lo, upper=hi, velocity=3.0, effort=100.0))
    return KinematicTree.from_dh("puma560", rows, convention="standard", base="base", tool="tool")


def _f(v):
    from fractions import Fraction

    return Fraction(repr(float(v)))


def build():
    s = TreeSystem(tree(), "puma560", title="PUMA 560 arm (standard DH)")
    s.constant("DH_TABLE", DH)
    s.frames(["tool"])
    s.frame_output("tool")
    s.dynamics()
    s.regressor()
    return s
