"""Arm-file fragments shared by the tests of arm files, validation and the CLI."""

#: The paper's motor (section 6.1), every quantity with its unit.
MOTOR = """
[motor]
inertia = "6.24693e-4 kg*m^2"
viscous_friction = "1.3739e-3 N*m*s/rad"
torque_constant = "0.246759 N*m/A"
coulomb_friction = "0.0325735 N*m"
current_limit = "3 A"
"""

#: The single-mass arm's identified beam (24)-(25).
SINGLE_MASS_BEAM = """
[beam]
masses = ["54 g"]
stiffness = [["-2362.5 g/s^2"]]
input = ["2362.5 g/s^2"]
coupling = ["-0.674 lbf*in/rad"]
coupling_motor = "0.674 lbf*in/rad"
"""
