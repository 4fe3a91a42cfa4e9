"""usv-guidance: MAVLink companion guidance for unmanned surface vessels.

An improved artificial potential field (APF) planner that escapes local minima through a
particle-swarm virtual target, a MAVLink companion service that streams its setpoints to an
ArduPilot Rover/boat autopilot, and a built-in mock SITL that behaves like ArduPilot Rover
(motorboat) on the wire and in the water.
"""

__version__ = "0.1.0"
__all__ = ["__version__"]
