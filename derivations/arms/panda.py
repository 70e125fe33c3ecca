"""Franka Emika Panda (7 DOF) from its URDF, fingers locked: dynamics, regressor with friction and armature.

The URDF is ``robots/panda.urdf``, the Panda of the example-robot-data package (Franka's
franka_ros description, Apache 2.0 licence, ``robots/LICENSE.panda``), kept here so the derivation
needs no test dependency. The two finger joints are locked closed (one mimics the other, which the
recursion does not model); their links ride on the hand as part of the last body. The script adds
what an identification needs: per-joint viscous and Coulomb friction and rotor inertia (armature),
at zero by default (the URDF gives none that Pinocchio reads), and the hand's frame as the output.
"""

from pathlib import Path

from dynagen.authoring import TreeSystem

HERE = Path(__file__).resolve().parent


def build():
    s = TreeSystem.from_urdf(HERE / "robots" / "panda.urdf", "panda", title="Franka Emika Panda arm",
                         locked={"panda_finger_joint1": 0.0, "panda_finger_joint2": 0.0})
    s.armature(0.0)
    s.friction(viscous=0.0, coulomb=0.0, smoothing=0.01)
    s.frames(["panda_hand_tcp", "panda_link8"])
    s.frame_output("panda_hand_tcp")
    s.dynamics()
    s.regressor()
    return s
