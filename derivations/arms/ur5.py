"""Universal Robots UR5 (6 DOF) from its URDF: the rigid-body dynamics, the regressor and its base parameters.

The URDF is ``robots/ur5.urdf``, the UR5 of the example-robot-data package (ros-industrial's
ur_description, BSD licence), kept here so the derivation needs no test dependency. Everything is
derived by recursive Newton-Euler (:mod:`dynagen.symbolic.newton_euler`) and checked against
Pinocchio in ``tests/systems/test_arms.py``.
"""

from pathlib import Path

from dynagen.authoring import TreeSystem

HERE = Path(__file__).resolve().parent


def build():
    s = TreeSystem.from_urdf(HERE / "robots" / "ur5.urdf", "ur5", title="UR5 arm")
    s.frames(["tool0"])
    s.frame_output("tool0")
    s.dynamics()
    s.regressor()
    return s
