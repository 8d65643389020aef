"""Rigorous model of the reactive batch distillation column (Eq. 22, Table 2).

Stages, top to bottom: 1 total isothermal condenser with the reflux drum (which is also
the distillate receiver), 2 top tray, 3-5 internal trays, 6 reactor/reboiler (the only
stage where reactions run). Units inside: kmol, K, s, kW = kJ/s.

State vector (NY = 38):
    nR   (8)  reactor liquid mole numbers, all species
    TR   (1)  reactor temperature
    nT   (16) tray liquid mole numbers, trays 2..5 x 4 volatile species (top tray first)
    nD   (4)  drum liquid, volatile species
    xr   (5)  reaction extents of the basis reactions (extents.py), reactor
    xm   (4)  flow extents of the volatile species exchanged by the reactor
The extents are integrated with the balances, so they share the integrator's error
control; extents.py reconstructs nR from them (Eq. 23-24).

Phase behaviour: stage equilibrium, NRTL liquid, ideal vapour at 1 atm, negligible vapour
holdup. Reactor below its bubble point: no vapour, T rises with Q. At the bubble point
the vapour flow follows a stiff boiling law V = k_b s ln(1 + exp((TR - Tb)/s)) (smooth
max(0, k_b (TR - Tb))): with k_b = 1 kmol/(s K) the superheat stays ~V/k_b < 0.02 K, so
TR tracks the bubble point and V is set by the energy balance, without switching the
equations (an index-1 DAE replaced by a stiff ODE, which keeps BDF happy).

Trays: constant molar overflow (equal molar latent heats, adiabatic trays, tray sensible
heat neglected), so the vapour flow V is the same on all trays; the liquid leaves a tray
over a weir, L_i = max(0, M_i - M_weir) / tau_tray (smoothed over 1 % of M_weir), so a
tray keeps its dead holdup M_weir (the trays start wet with M_weir of water).
Tray temperatures are bubble points of the tray liquid, solved inside the RHS by a
vectorised Newton, warm started.
Reflux: the set value L_set is drawn from the drum, smoothly cut to 0 as the drum
empties (L = L_set M_D / (M_D + m_cut)); the reflux only matters once something has
distilled, as in the paper.

Energy balance of the reactor (per species cp, h_j = cp_j (T - T_ref)):
    C dTR/dt = Q + sum_l (-dH_l) r_l + L_in sum_j x_in,j cp_j (T_in - TR) - V sum_j y_j lambda_j(TR)
with C = sum_j n_j cp_j + C_vessel: the reflux term cools the reactor when the tray above
is colder and heats it when warmer; the reflux also brings water back, which lowers the
bubble point.
"""
from __future__ import annotations

import numpy as np

from .kinetics import NC, STOICH, Kinetics, independent_reactions
from .thermo import Thermo, load

N_TRAYS = 4  # top tray + 3 internal trays
NV = 4  # volatile species
I_NR = slice(0, 8)
I_TR = 8
I_NT = slice(9, 9 + N_TRAYS * NV)
I_ND = slice(25, 29)
I_XR = slice(29, 34)
I_XM = slice(34, 38)
NY = 38

# heat capacities of the liquid [kJ/(kmol K)]; see docs/models/rbd.md
CP_DEFAULT = {'RCOOH1D': 200.0, 'RCOOH2D': 200.0, 'RCOOHS': 295.0, 'ROH': 190.0,
              'RCOOR1D': 315.0, 'RCOOR2D': 315.0, 'RCOORS': 410.0, 'H2O': 75.3}


def softplus(z):
    return np.where(z > 30.0, z, np.log1p(np.exp(np.minimum(z, 30.0))))


class RbdColumn:
    """RHS of the column; p = cfg.rbd (or RbdSettings() for the defaults)."""

    def __init__(self, p):
        self.p = p
        d = load()
        self.species = d['species']
        self.vol = d['volatile']  # indices of the 4 volatile species in the 8
        self.th_R = Thermo()
        self.th_T = Thermo(self.vol)
        self.kin = Kinetics(p.kinetics)
        self.cp = np.array([float(p.cp[s]) for s in self.species])
        self.cp_v = self.cp[self.vol]
        self.C_vessel = float(p.C_vessel)
        self.tau_tray = float(p.tau_tray)
        self.k_boil = float(p.k_boil)
        self.s_boil = float(p.s_boil)
        self.m_cut = float(p.drum_cut)
        self.M_weir = float(p.tray_weir)
        self.s_weir = 0.01 * self.M_weir
        self.nmin = 1e-12
        self.basis, self.Cb = independent_reactions()
        self.W = np.zeros((NC, NV))
        self.W[self.vol, np.arange(NV)] = 1.0
        self._Tb_R = np.array(400.0)
        self._Tb_T = np.full(N_TRAYS, 373.15)
        self.Q = 0.0
        self.L_set = 0.0

    # ---- algebraic part: everything the balances need, vectorised over columns --------
    def algebraic(self, Y):
        """Y (NY,) or (NY, m) -> dict of flows / temperatures with a leading column axis."""
        Y = np.asarray(Y, dtype=float)
        Ym = Y.T if Y.ndim == 2 else Y[None, :]
        m = Ym.shape[0]
        nR = np.maximum(Ym[:, I_NR], 0.0)
        TR = Ym[:, I_TR]
        nT = np.maximum(Ym[:, I_NT].reshape(m, N_TRAYS, NV), self.nmin)
        nD = np.maximum(Ym[:, I_ND], 0.0)
        xR = nR / nR.sum(axis=1, keepdims=True)
        TbR, yR = self.th_R.bubble_point(xR, self._Tb_R)  # warm start, broadcast
        self._Tb_R = TbR[0].copy()
        MT = nT.sum(axis=2)
        xT = nT / MT[..., None]
        TT, yT = self.th_T.bubble_point(xT, self._Tb_T)
        self._Tb_T = TT[0].copy()
        s = self.s_boil
        V = self.k_boil * s * softplus((TR - TbR) / s)
        MD = nD.sum(axis=1)
        xD = nD / np.maximum(MD, 1e-300)[:, None]
        L_ref = self.L_set * MD / (MD + self.m_cut)
        L_out = self.s_weir * softplus((MT - self.M_weir) / self.s_weir) / self.tau_tray
        r = self.kin.rates(nR, TR)
        lam = self.th_T.latent_heat(TR)  # (m, 4) kJ/kmol: th_T holds the volatile species
        return dict(nR=nR, TR=TR, TbR=TbR, yR=yR[:, self.vol], V=V, nT=nT, xT=xT, TT=TT,
                    yT=yT, MT=MT, L_out=L_out, xD=xD, MD=MD, L_ref=L_ref, r=r, lam=lam,
                    C=nR @ self.cp + self.C_vessel)

    def rhs(self, t, Y):
        a = self.algebraic(Y)
        m = a['V'].shape[0]
        V = a['V'][:, None]
        dY = np.empty((m, NY))
        # trays: liquid from above (reflux on the top tray), vapour from below
        Lx = a['L_out'][..., None] * a['xT']  # (m, trays, 4) liquid leaving each tray
        liq_in = np.concatenate([(a['L_ref'][:, None] * a['xD'])[:, None, :], Lx[:, :-1]],
                                axis=1)
        vap_in = np.concatenate([a['yT'][:, 1:], a['yR'][:, None, :]], axis=1) * V[..., None]
        dnT = liq_in + vap_in - Lx - V[..., None] * a['yT']
        dY[:, I_NT] = dnT.reshape(m, -1)
        # drum: total condenser of the top tray's vapour, reflux drawn from it
        dY[:, I_ND] = V * a['yT'][:, 0] - a['L_ref'][:, None] * a['xD']
        # reactor
        exch = Lx[:, -1] - V * a['yR']  # (m, 4) net inflow of the volatile species
        r = a['r']
        dY[:, I_NR] = r @ STOICH + exch @ self.W.T
        L_in = a['L_out'][:, -1]
        T_in = a['TT'][:, -1]
        sens = L_in * (a['xT'][:, -1] @ self.cp_v) * (T_in - a['TR'])
        latent = a['V'] * np.sum(a['yR'] * a['lam'], axis=1)
        dY[:, I_TR] = (self.Q + self.kin.heat(r) + sens - latent) / a['C']
        dY[:, I_XR] = r @ self.Cb.T
        dY[:, I_XM] = exch
        return dY.T if np.ndim(Y) == 2 else dY[0]

    # ---- the terms of the reduced model Eq. 26 at a state --------------------------------
    def lpv_terms(self, Y) -> dict:
        """dT/dt = -theta T + alpha Q + d' (per second) with theta = L_in cp_in / C,
        alpha = 1/C, d' = alpha_L L T_in + beta r + kappa V (the paper's three terms)."""
        a = self.algebraic(Y)
        L_in = a['L_out'][:, -1]
        cp_in = a['xT'][:, -1] @ self.cp_v
        C = a['C']
        theta = L_in * cp_in / C
        dL = L_in * cp_in * a['TT'][:, -1] / C
        dr = self.kin.heat(a['r']) / C
        dV = -a['V'] * np.sum(a['yR'] * a['lam'], axis=1) / C
        return dict(theta=theta, alpha=1.0 / C, d_L=dL, d_r=dr, d_V=dV, d=dL + dr + dV,
                    V=a['V'], L_in=L_in, T_in=a['TT'][:, -1], TbR=a['TbR'], TT=a['TT'],
                    L_ref=a['L_ref'], C=C)

    # ---- initial state ---------------------------------------------------------------
    def initial_state(self, n_acid: float, n_glycol: float, T0: float,
                      tray_holdup: float, drum_holdup: float, n_water: float = 0.0) -> np.ndarray:
        Y = np.zeros(NY)
        nR = np.zeros(NC)
        nR[self.species.index('RCOOH1D')] = n_acid
        nR[self.species.index('ROH')] = n_glycol
        nR[self.species.index('H2O')] = n_water
        Y[I_NR] = nR
        Y[I_TR] = T0
        w = list(self.vol).index(self.species.index('H2O'))
        nT = np.zeros((N_TRAYS, NV))
        nT[:, w] = tray_holdup  # trays wet with a little water (a composition is needed)
        Y[I_NT] = nT.reshape(-1)
        Y[I_ND.start + w] = drum_holdup
        self._Tb_R = np.array(450.0)
        self._Tb_T = np.full(N_TRAYS, 373.15)
        return Y
