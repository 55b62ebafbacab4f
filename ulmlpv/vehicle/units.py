"""Unit factors and physical constants shared by the plant, its presets and the profiles.

Speeds: v [km/h] = KMH_PER_MS * v [m/s]. Rotation: n [rpm] = RPM_PER_RADS * w [rad/s].
"""

from __future__ import annotations

#: km/h per m/s.
KMH_PER_MS = 3.6
#: rpm per rad/s (60 / 2 pi).
RPM_PER_RADS = 60.0 / (2.0 * 3.141592653589793)
#: Standard gravity, m/s^2.
G_STD = 9.81
