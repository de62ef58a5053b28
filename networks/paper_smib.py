"""paper-smib: the paper's Section IV test system (Table II).

One grid-forming converter behind the tie-line inductance L_g = 0.2 mH to an
ideal 0.69 kV, 50 Hz grid.  Base: the converter rating, 6 MVA / 0.69 kV, so
Z_b = 0.69^2 / 6 = 0.07935 ohm and x = 2 pi 50 L_g / Z_b = 0.7918 pu
(SCR = 1 / x = 1.263).  The tie line is the converter's coupling impedance,
so that the PCC is the ideal grid bus: the controller's local model
(z_m = z_c, u = PCC voltage) is then exactly the paper's eq. (5).
Dispatch: P_ref = 2 MW, Q_ref = 0.5 Mvar at the converter voltage v.
"""

from __future__ import annotations

import numpy as np

from gridforming.case import CaseBuilder

NAME = "paper-smib"
DESCRIPTION = "Paper Table II: one 6 MVA / 0.69 kV converter behind L_g = 0.2 mH to an ideal grid"

S_N_MVA = 6.0
V_N_KV = 0.69
F0_HZ = 50.0
L_G_H = 0.2e-3


def build(p_mw: float = 2.0, q_mvar: float = 0.5, l_g: float = L_G_H):
    zb = V_N_KV**2 / S_N_MVA
    x = 2 * np.pi * F0_HZ * l_g / zb
    b = CaseBuilder(NAME, S_N_MVA, F0_HZ, DESCRIPTION)
    b.bus("grid", V_N_KV)
    b.source("grid", "grid", v=1.0, z=0.0)
    b.converter("vsc", "grid", S_N_MVA, z=1j * x, p=p_mw / S_N_MVA, q=q_mvar / S_N_MVA, mode="pq")
    case = b.build()
    case.meta.update({"L_g_H": l_g, "scr": 1.0 / x})
    return case
