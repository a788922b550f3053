"""Batched (vectorised over gain sets) copy of the Theorem 2.4.1 closed loop, for screening only.

The search of ``ch2_open_reproductions.py`` runs many gain sets of Example 2.5.1 case E and of
Example 2.5.2 (S).  One Python-level RK4 loop over a batch of B configurations costs about as
much as one configuration through :class:`refswarm.agents.control.compensator.AdaptiveCompensator`, so
screening uses this file and every finalist is re-run through the real setup
(``refswarm.missions.reproduce.ch2_setups``).  The algebra is docs/ch02-saturation.md §3.3 (variants V1, Λ = I, scalar
gains), with the sign correction F4, ``dx_r1`` in (2.38) (F3), the post-step amplitude clip of
§3.4 and the Θr-singularity stop of §3.5 (a stopped configuration is frozen and flagged).
``check_against_reference`` compares it with the real implementation (run this file: it
prints the largest state difference over 6 s of case E at h = 2e-3, measured 2e-14).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from refswarm.agents.control.design import lqr_gain


@dataclass
class Batch:
    """B configurations of one example: per-configuration design matrices and initial state."""

    n: int
    m: int
    s: int
    Ar: np.ndarray  # (B,n,n)
    Br: np.ndarray  # (B,n,m)
    P: np.ndarray  # (B,n,n)
    K: np.ndarray  # (B,m,n)
    kl: np.ndarray  # (B,)
    Tr: np.ndarray  # (B,)
    g1: np.ndarray
    gr: np.ndarray
    g2: np.ndarray
    g3: np.ndarray
    ku: np.ndarray
    z0: np.ndarray  # (B, state)
    plant: str  # "lienard" | "spacecraft"
    u_max: float
    du_max: float
    amp_feedback: bool = True  # False: amplitude enforced on u but not fed back into r
    rd_mode: str = "inversion"  # "prefilter": r_d = z_d (the reading the spec rejected, F17)

    @property
    def B(self) -> int:
        return self.z0.shape[0]


def _design(Ar, Br, R1, R2):
    P, K = lqr_gain(Ar, Br, R1, R2)
    return P, K


def lienard_batch(configs: list[dict], u_max=0.53, du_max=2.0) -> Batch:
    """Example 2.5.1 configurations; keys theta2 (θ_ref,2), kl, Tr, g1, gr, g2, g3, ku, xr2_0, u0."""
    n, m, s = 2, 1, 4
    rows = []
    cache = {}
    for c in configs:
        th2 = c.get("theta2", -1.6)
        if th2 not in cache:
            Ar = np.array([[0.0, 1.0], [-4.0, th2]])
            Br = np.array([[0.0], [4.0]])
            cache[th2] = (Ar, Br) + _design(Ar, Br, np.eye(2), np.eye(1))
        rows.append(cache[th2])
    z0 = []
    for c in configs:
        z = list(c.get("x0", [1.0, 1.0])) + list(c.get("xr1_0", [0.0, 0.0]))
        z += [c.get("xr2_0", 0.0), c.get("u0", 0.0)]
        z += list(c.get("T1_0", [-1.0, -1.0, 0.0, 1.0, 1.0, 0.0, 4.0]))  # printed Theta1_0
        z += [c.get("thr0", 2.0)]
        z += list(c.get("T2_0", [0, 0, 0, 0, 0, 3.0, 3.0, -1.0, -1.0, 3.0]))  # printed Theta2_0
        z += list(c.get("T3_0", [0.0, 4.0]))
        z0.append([float(v) for v in z])
    return _mk(configs, rows, n, m, s, np.array(z0, float), "lienard", u_max, du_max)


def spacecraft_batch(configs: list[dict], u_max=1.0, du_max=0.5) -> Batch:
    """Example 2.5.2 (S) configurations; keys kl, Tr, g1, gr, g2, g3, ku, u0 (3,), xr2_0 (3,)."""
    n = m = 3
    s = 9
    Ar = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-8.0, -12.0, -6.0]])
    Br = np.eye(3)
    P, K = _design(Ar, Br, np.eye(3), 0.1 * np.eye(3))
    rows = [(Ar, Br, P, K)] * len(configs)
    z0 = []
    x0 = np.array([0.4, 0.2, -0.2])
    for c in configs:
        T1 = np.hstack([np.eye(3), np.zeros((3, 6)), np.eye(3), np.zeros((3, 3))])
        T1 = np.asarray(c.get("T1_0", T1), float)
        T2 = np.asarray(c.get("T2_0", np.hstack([-np.eye(3), np.zeros((3, 9))])), float)
        T3 = np.asarray(c.get("T3_0", np.zeros((3, 3))), float)
        thr0 = np.asarray(c.get("thr0", np.eye(3)), float)
        z = np.concatenate(
            [
                x0,
                x0,
                np.asarray(c.get("xr2_0", np.zeros(3)), float),
                np.asarray(c.get("u0", np.zeros(3)), float),
                T1.ravel(),
                thr0.ravel(),
                T2.ravel(),
                T3.ravel(),
            ]
        )
        z0.append(z)
    return _mk(configs, rows, n, m, s, np.array(z0), "spacecraft", u_max, du_max)


def _mk(configs, rows, n, m, s, z0, plant, u_max, du_max) -> Batch:
    def arr(key, default):
        return np.array([float(c.get(key, default)) for c in configs])

    return Batch(
        n=n,
        m=m,
        s=s,
        Ar=np.stack([r[0] for r in rows]),
        Br=np.stack([r[1] for r in rows]),
        P=np.stack([r[2] for r in rows]),
        K=np.stack([r[3] for r in rows]),
        kl=arr("kl", 1.0),
        Tr=arr("Tr", 1.0),
        g1=arr("g1", 10.0),
        gr=arr("gr", 10.0),
        g2=arr("g2", 10.0),
        g3=arr("g3", 10.0),
        ku=arr("ku", 10.0),
        z0=z0,
        plant=plant,
        u_max=u_max,
        du_max=du_max,
    )


# --------------------------------------------------------------------------- plants
_IB = np.array([[20.0, 0.0, 0.9], [0.0, 17.0, 0.0], [0.9, 0.0, 15.0]])
_IB_INV = np.linalg.inv(_IB)


def _plant(kind, x, u):
    if kind == "lienard":
        x1, x2 = x[:, 0], x[:, 1]
        d2 = -x1 - np.tanh(x1) - 2.0 * (x1**4 - 1.0) * x2 + 3.0 * u[:, 0]
        return np.stack([x2, d2], axis=1)
    Ix = x @ _IB.T
    return (u - np.cross(x, Ix)) @ _IB_INV.T


def _regressor(kind, x):
    if kind == "lienard":
        x1, x2 = x[:, 0], x[:, 1]
        F = np.stack([x1, x2, np.tanh(x1), x1**4 * x2], axis=1)
        B = x.shape[0]
        J = np.zeros((B, 4, 2))
        J[:, 0, 0] = 1.0
        J[:, 1, 1] = 1.0
        J[:, 2, 0] = 1.0 / np.cosh(x1) ** 2
        J[:, 3, 0] = 4 * x1**3 * x2
        J[:, 3, 1] = x1**4
        return F, J
    x1, x2, x3 = x[:, 0], x[:, 1], x[:, 2]
    F = np.stack([x1, x2, x3, x1 * x1, x2 * x2, x3 * x3, x1 * x2, x2 * x3, x3 * x1], axis=1)
    B = x.shape[0]
    J = np.zeros((B, 9, 3))
    J[:, 0, 0] = J[:, 1, 1] = J[:, 2, 2] = 1.0
    J[:, 3, 0] = 2 * x1
    J[:, 4, 1] = 2 * x2
    J[:, 5, 2] = 2 * x3
    J[:, 6, 0], J[:, 6, 1] = x2, x1
    J[:, 7, 1], J[:, 7, 2] = x3, x2
    J[:, 8, 0], J[:, 8, 2] = x3, x1
    return F, J


def _rd(bt: Batch, t: float) -> np.ndarray:
    """Exact-inversion r_d (§3.6) per configuration; zero for regulation."""
    if bt.plant == "spacecraft":
        return np.zeros((bt.B, bt.m))
    w = np.pi / 5.0
    if bt.rd_mode == "prefilter":
        return np.full((bt.B, 1), np.sin(w * t))
    s, c = np.sin(w * t), np.cos(w * t)
    xd = np.array([s, w * c])
    dxd = np.array([w * c, -w * w * s])
    ddxd = np.array([-w * w * s, -(w**3) * c])
    # Br = [0, 4]^T: pinv picks the second row / 4
    xr2d = (dxd[1] - bt.Ar[:, 1, :] @ xd) / 4.0
    dxr2d = (ddxd[1] - bt.Ar[:, 1, :] @ dxd) / 4.0
    return (xr2d + bt.Tr * dxr2d)[:, None]


def slices(bt: Batch) -> dict[str, slice]:
    n, m, s = bt.n, bt.m, bt.s
    q = s + m + n
    sizes = [("x", n), ("xr1", n), ("xr2", m), ("u", m), ("T1", m * q), ("Tr", m * m)]
    sizes += [("T2", n * (s + m)), ("T3", m * n)]
    out, k = {}, 0
    for name, size in sizes:
        out[name] = slice(k, k + size)
        k += size
    return out


def rhs(bt: Batch, t: float, z: np.ndarray, sl: dict) -> tuple[np.ndarray, dict]:
    n, m, s = bt.n, bt.m, bt.s
    Bn = z.shape[0]
    q = s + m + n
    x = z[:, sl["x"]]
    xr1 = z[:, sl["xr1"]]
    xr2 = z[:, sl["xr2"]]
    u = z[:, sl["u"]]
    T1 = z[:, sl["T1"]].reshape(Bn, m, q)
    Thr = z[:, sl["Tr"]].reshape(Bn, m, m)
    T2 = z[:, sl["T2"]].reshape(Bn, n, s + m)
    T3 = z[:, sl["T3"]].reshape(Bn, m, n)
    e = x - xr1
    p = np.einsum("bij,bj->bi", bt.P, e)
    p2 = p[:, n - m :]
    F, J = _regressor(bt.plant, x)
    Ke = np.einsum("bij,bj->bi", bt.K, e)
    phi1 = np.concatenate([F, Ke, (-0.5 * bt.kl)[:, None] * p], axis=1)
    ud = np.einsum("bij,bj->bi", T1, phi1) + np.einsum("bij,bj->bi", Thr, xr2)
    eu = u - ud
    phi2 = np.concatenate([F, u], axis=1)
    N = np.concatenate([bt.K, (-0.5 * bt.kl)[:, None, None] * bt.P], axis=1)  # (B,m+n,n)
    T11 = T1[:, :, :s]
    T12 = T1[:, :, s:]
    h = np.einsum("bis,bsn->bin", T11, J) + np.einsum("bik,bkn->bin", T12, N)
    a1 = bt.g1 * np.sum(phi1 * phi1, axis=1)
    ar = bt.gr * np.sum(xr2 * xr2, axis=1)
    dxr1 = np.einsum("bij,bj->bi", bt.Ar, xr1) + np.einsum("bij,bj->bi", bt.Br, xr2)
    Ndx = np.einsum("bkn,bn->bk", N, dxr1)
    Arx = np.einsum("bij,bj->bi", bt.Ar, x)
    dx_model = Arx + np.einsum("bij,bj->bi", T2, phi2)
    c = (
        -(a1 + ar)[:, None] * p2
        - np.einsum("bik,bk->bi", T12, Ndx)
        - np.einsum("bij,bj->bi", Thr, xr2) / bt.Tr[:, None]
        + np.einsum("bin,bn->bi", h, dx_model)
        - 2.0 * np.einsum("bij,bj->bi", T3, p)
        - bt.ku[:, None] * eu
    )
    rd = _rd(bt, t)
    w = c + np.einsum("bij,bj->bi", Thr, rd) / bt.Tr[:, None]
    sig = np.where((np.abs(u) >= bt.u_max) & (u * w > 0.0), 0.0, 1.0)
    aw = np.abs(w)
    sig = np.minimum(sig, np.where(aw > bt.du_max, bt.du_max / np.where(aw > 0, aw, 1.0), 1.0))
    du = sig * w
    if not bt.amp_feedback:
        # alternative reading: only the rate limit is fed back into r (2.73); the amplitude
        # bound is enforced on the integrator alone (as a clamped integrator would)
        sig_r = np.minimum(
            1.0, np.where(aw > bt.du_max, bt.du_max / np.where(aw > 0, aw, 1.0), 1.0)
        )
        du_r = sig_r * w
    else:
        du_r = du
    if m == 1:
        corr = (du_r - w) / Thr[:, :, 0]
    else:
        Ths = np.nan_to_num(Thr)
        det = np.linalg.det(Ths)
        bad = ~(np.abs(det) > 1e-12)  # singular stages: flagged by run() after the step
        Ths[bad] = np.eye(m)
        corr = np.linalg.solve(Ths, (du_r - w)[:, :, None])[:, :, 0]
    r = rd + bt.Tr[:, None] * corr
    dz = np.empty_like(z)
    dz[:, sl["x"]] = _plant(bt.plant, x, u)
    dz[:, sl["xr1"]] = dxr1
    dz[:, sl["xr2"]] = (r - xr2) / bt.Tr[:, None]
    dz[:, sl["u"]] = du
    dz[:, sl["T1"]] = (-p2[:, :, None] * (bt.g1[:, None] * phi1)[:, None, :]).reshape(Bn, -1)
    dz[:, sl["Tr"]] = (-p2[:, :, None] * (bt.gr[:, None] * xr2)[:, None, :]).reshape(Bn, -1)
    hTeu = np.einsum("bin,bi->bn", h, eu)
    dz[:, sl["T2"]] = (-hTeu[:, :, None] * (bt.g2[:, None] * phi2)[:, None, :]).reshape(Bn, -1)
    dz[:, sl["T3"]] = (eu[:, :, None] * (bt.g3[:, None] * p)[:, None, :]).reshape(Bn, -1)
    return dz, {"r": r, "du": du, "sig": sig}


def run(bt: Batch, horizon: float, h: float, every: int = 10):
    """RK4 over the batch.  Returns (t, Z (k,B,state), failed_at (B,) with nan = never)."""
    sl = slices(bt)
    z = bt.z0.copy()
    n_steps = int(round(horizon / h))
    failed = np.full(bt.B, np.nan)
    ts, zs = [0.0], [z.copy()]
    alive = np.ones(bt.B, bool)
    for k in range(n_steps):
        t = k * h
        with np.errstate(all="ignore"):
            k1, _ = rhs(bt, t, z, sl)
            k2, _ = rhs(bt, t + 0.5 * h, z + 0.5 * h * k1, sl)
            k3, _ = rhs(bt, t + 0.5 * h, z + 0.5 * h * k2, sl)
            k4, _ = rhs(bt, t + h, z + h * k3, sl)
            zn = z + (h / 6.0) * (k1 + 2 * k2 + 2 * k3 + k4)
        zn[:, sl["u"]] = np.clip(zn[:, sl["u"]], -bt.u_max, bt.u_max)
        Thr = zn[:, sl["Tr"]].reshape(bt.B, bt.m, bt.m)
        if bt.m == 1:
            sing = np.abs(Thr[:, 0, 0]) <= 1e-300
        else:
            sv = np.linalg.svd(np.nan_to_num(Thr), compute_uv=False)
            sing = sv[:, -1] < 1e-6 * sv[:, 0]
        bad = alive & (
            ~np.all(np.isfinite(zn), axis=1) | sing | (np.abs(zn[:, sl["x"]]).max(1) > 1e3)
        )
        if np.any(bad):
            failed[bad] = t + h
            alive &= ~bad
        zn[~alive] = z[~alive]
        z = zn
        if (k + 1) % every == 0 or k + 1 == n_steps:
            ts.append((k + 1) * h)
            zs.append(z.copy())
    return np.array(ts), np.array(zs), failed


def check_against_reference(horizon: float = 6.0, h: float = 2e-3) -> float:
    """Largest absolute difference of the full closed-loop state between this batch (one
    configuration: the printed case E data, default gains) and the real
    :class:`AdaptiveCompensator` loop of ``ch2_setups.lienard("E")``, at every step."""
    from refswarm.missions.reproduce import ch2_setups
    from refswarm.missions.reproduce.ch2 import simulate

    bt = lienard_batch([{}])
    _, zs, failed = run(bt, horizon, h, every=1)
    setup = ch2_setups.lienard("E", h=h, horizon=horizon)
    ref = simulate(setup).traj.x
    if not np.isnan(failed[0]) or zs.shape[0] != ref.shape[0]:
        return float("inf")
    sl, cs, n = slices(bt), setup.controller.slices, bt.n
    pairs = [("xr1", "xr1"), ("xr2", "xr2"), ("u", "u"), ("T1", "Theta1"), ("Tr", "Theta_r")]
    pairs += [("T2", "Theta2"), ("T3", "Theta3")]
    zb = zs[:, 0, :]
    diff = np.abs(zb[:, sl["x"]] - ref[:, :n]).max()
    for mine, theirs in pairs:
        diff = max(diff, np.abs(zb[:, sl[mine]] - ref[:, n:][:, cs[theirs]]).max())
    return float(diff)


if __name__ == "__main__":
    d = check_against_reference()
    print(f"ch2_batch vs AdaptiveCompensator, case E, 6 s at h = 2e-3: max |dz| = {d:.2e}")
