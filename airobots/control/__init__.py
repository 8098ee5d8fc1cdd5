"""The ground station: modes, references, controllers, allocation, joypad.

`StationCore` is the logic of one control period; `airobots.control.udp`
runs it on the AIRobots UDP protocol; `airobots.control.demo` flies the
default mission against the simulator.
"""
