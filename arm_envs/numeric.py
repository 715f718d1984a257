"""Small numeric helpers shared by the env and the IK solver."""

from __future__ import annotations

import numpy as np

#: `np.clip`'s ufunc: the same elementwise clip, without np.clip's ~1.5 us of Python dispatch per
#: call (the IK solver clips every iterate, the env every action). numpy keeps it at
#: `np._core.umath.clip`; a numpy that keeps it elsewhere gets the public function, only slower.
try:
    clip = np._core.umath.clip  # type: ignore[attr-defined]  # private: not in numpy's stubs
except AttributeError:
    clip = np.clip
