"""The paper's nominal bot and rig (Sec. II): the numbers the controller assumes before it
has learned anything, which the simulator's ``RigParams()`` defaults to and the control
loop reads without importing the simulator.  Units: µm, Hz."""
import math

RADIUS_UM = 12.0  # the ~24 µm sphere
SLIP = 0.05  # translation per turn / (2π radius): near-wall rolling is lossy
F_STEPOUT_HZ = 25.0  # step-out frequency in a circular unit-amplitude field
A0_UM = 2 * math.pi * RADIUS_UM * SLIP  # eq. 2's a0, µm per turn, for a vertical rotating field
