"""The MAVLink link: pure message builders, autopilot strategies, sockets and the fleet.

Only this package (and ``sitl``) imports pymavlink.
"""

from __future__ import annotations
