"""The bounds of the twin's inputs and parameters, in one place.

Everything that validates an operating condition (the drive, the parameter files, the command
line, the wire codec) reads its bounds here, so that a limit is changed once. Plain numbers
only: importing this module costs nothing.
"""

from __future__ import annotations

MAX_SPEED_RPM = 20_000.0
"""Highest driving-gear speed, rpm: the stepper's 25 us step resolves the mesh frequency
(z_p omega) with more than 6 steps per period up to here."""
MAX_TORQUE_ABS_NM = 1e5
"""Largest torque magnitude, N m (mean, amplitude or load step)."""
MAX_GRAVITY_M_PER_S2 = 100.0
"""Largest gravity magnitude accepted in a parameter file."""
MAX_CLEARANCE_M = 1e-3
"""Largest bearing clearance (1 mm: two orders above any real ball bearing's)."""
MAX_BACKLASH_M = 1e-3
"""Largest half backlash and static transmission error amplitude."""
MAX_ECCENTRICITY_M = 0.01
"""Largest offset of a gear's centre of mass."""
MAX_TEETH = 1000
"""Most teeth on a gear (the stiffness tables and the contact search assume far fewer)."""
MAX_PARAMETER_FILE_BYTES = 1 << 20
"""Largest parameter file read (1 MiB; a full set is about 4 kB)."""
MAX_PARAMETER_FILE_DEPTH = 8
"""Deepest nesting of JSON accepted in a parameter file (a set needs 3 levels)."""
