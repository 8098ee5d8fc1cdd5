"""Pure maths: frames, vehicle parameters, aerodynamics, delta kinematics, scene data.

Only the standard library and numpy; the simulator and the ground station
build on these modules.
"""
