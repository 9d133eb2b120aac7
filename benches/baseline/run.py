"""NumPy/SciPy versions of the steps `cargo bench --bench control` and `--bench lloyd` time, at
the same sizes, for the README's ratios: what a user would otherwise write.

Run by `scripts/bench.sh` (which makes a venv with numpy and scipy); alone:
`python3 benches/baseline/run.py`. Prints one line per figure, the median of repeated runs.
"""

import timeit

import numpy as np
from scipy.spatial import cKDTree


def median_time(fn, number, repeat=7):
    runs = timeit.repeat(fn, number=number, repeat=repeat)
    return float(np.median(runs)) / number


# --- one control step: 1 UAV, 12 neighbours, 10 obstacles (the geometry of benches/control.rs) ---
R_S, R_D, K_C1, K_C2, REP_MAX = 1.0, 2.0, 1.5, 1.0, 20.0
KP, KV = np.array([3.0, 3.0, 3.0]), np.array([5.0, 5.0, 5.0])
K_V, K_R, K_O1, K_O2, FOV = np.array([0.1, 0.5, 0.1]), 0.5, 5.0, 1.0, np.radians(60.0)
SHELL, SHELL_GAIN = 1.0, 1.5
A_HOR, A_UP, A_DOWN, V_HOR, V_UP, V_DOWN, TAU = 5.0, 4.0, 3.0, 5.0, 3.0, 1.5, 0.1

own_p, own_v = np.array([0.0, 0.0, 5.0]), np.array([1.0, 0.1, 0.0])
ang = np.arange(12) * 2 * np.pi / 12
rad = np.where(np.arange(12) % 2 == 0, 1.6, 3.0)
nb_p = np.stack([rad * np.cos(ang), rad * np.sin(ang), np.full(12, 5.0)], axis=1)
nb_v = np.tile([1.0, 0.0, 0.0], (12, 1))
k = np.arange(10)
ob_c = np.stack([2.5 + 0.3 * k, -3.0 + 0.6 * k, np.full(10, 5.0)], axis=1)
ob_sphere = k % 2 == 0
ob_r = np.where(ob_sphere, 0.8, 0.5)
ob_hz = np.where(ob_sphere, 0.0, 5.0)
goal_p, goal_v, barrier_v, dt = np.array([1.0, 0.5, 5.0]), np.array([1.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]), 0.02


def repulsion(gain, d, r_s, r_d):
    gap = np.maximum(d - r_s, 1e-12)
    f = gain * (1.0 / gap**2 - 1.0 / (r_d - r_s) ** 2)
    f = np.clip(f, 0.0, REP_MAX)
    return np.where(d <= r_s, REP_MAX, np.where(d >= r_d, 0.0, f))


def rot_z(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rot_y(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def control_step():
    u_f = -KP * (own_p - goal_p) - KV * (own_v - goal_v)
    # Collision (Eq. 7-8) with the braking term, all neighbours at once.
    p_ij = nb_p - own_p
    d = np.linalg.norm(p_ij, axis=1)
    dirs = p_ij / d[:, None]
    v_ij = nb_v - own_v
    closing = -(v_ij * dirs).sum(axis=1)
    brake = np.where(closing > 0, np.minimum(closing**2 / (2 * np.maximum(d - R_S, 1e-12)), REP_MAX), 0.0)
    brake = np.where(d < 2 * R_D, brake, 0.0)
    near = d < R_D
    push = repulsion(K_C1, d, R_S, R_D)
    u_c = (-dirs * (brake + np.where(near, push, 0.0))[:, None] + np.where(near[:, None], K_C2 * v_ij, 0.0)).sum(axis=0)
    # Nearest surface points: spheres, vertical cylinders (side, cap or rim).
    dv = own_p - ob_c
    radial = dv.copy()
    radial[:, 2] = 0.0
    rn = np.linalg.norm(radial, axis=1)
    sph_n = np.linalg.norm(dv, axis=1)
    dz_out = np.maximum(np.abs(dv[:, 2]) - ob_hz, 0.0)
    dr_out = np.maximum(rn - ob_r, 0.0)
    cyl_clear = np.hypot(dz_out, dr_out)
    clear = np.where(ob_sphere, sph_n - ob_r, cyl_clear)
    out_cyl = radial / rn[:, None] * (dr_out / np.maximum(cyl_clear, 1e-12))[:, None]
    out_cyl[:, 2] = np.sign(dv[:, 2]) * dz_out / np.maximum(cyl_clear, 1e-12)
    outward = np.where(ob_sphere[:, None], dv / sph_n[:, None], out_cyl)
    # Safety shell.
    in_shell = clear < SHELL
    rel_v = own_v
    cl = (rel_v * outward).sum(axis=1)
    shell = (outward * repulsion(SHELL_GAIN, clear, 0.0, SHELL)[:, None] - outward * np.where(cl < 0, K_C2 * cl, 0.0)[:, None])
    u_s = np.where(in_shell[:, None], shell, 0.0).sum(axis=0)
    # Pigeon obstacle term (3D, Eq. 18-24) for the obstacles in range and in the field of view.
    fdir = own_v / np.linalg.norm(own_v)
    x = fdir
    z = np.array([0.0, 0.0, 1.0]) - x * x[2]
    z /= np.linalg.norm(z)
    frame = np.stack([x, np.cross(z, x), z], axis=1)
    dvec = outward * (clear + np.where(ob_sphere, ob_r, ob_r))[:, None]
    dn = np.linalg.norm(dvec, axis=1)
    cosang = np.clip((-dvec @ fdir) / dn, -1.0, 1.0)
    seen = (clear <= R_D) & (np.arccos(cosang) <= FOV)
    u_o = np.zeros(3)
    for i in np.nonzero(seen)[0]:
        d_hat = dvec[i] / dn[i]
        grad_up = (np.linalg.norm(K_V * dvec[i]) - (R_D + ob_r[i])) * d_hat
        alpha = np.clip(np.pi / 2 * (R_D - clear[i]) / (R_D - R_S), 0.0, np.pi / 2)
        d_body = frame.T @ dvec[i]
        yaw = 1.0 if d_body[1] >= 0 else -1.0
        pitch = -(1.0 if d_body[2] >= 0 else -1.0)
        t = rot_y(pitch * alpha) @ rot_z(yaw * alpha)
        u_o += -K_O1 * grad_up - K_R * (frame @ (t @ d_body))
    if seen.any():
        u_o -= K_O2 * own_v
    safety = u_c + u_s + u_o
    # Priority mixer, speed limit, clamp.
    h = np.hypot(safety[0], safety[1])
    lam = 1.0
    if h <= A_HOR and -A_DOWN <= safety[2] <= A_UP:
        qa = u_f[0] ** 2 + u_f[1] ** 2
        qb = 2 * (safety[0] * u_f[0] + safety[1] * u_f[1])
        qc = h * h - A_HOR**2
        lam = min(1.0, max(0.0, (-qb + np.sqrt(max(qb * qb - 4 * qa * qc, 0.0))) / (2 * qa)))
        a = safety + lam * u_f
    else:
        a = safety
    horizon = 4 * TAU + dt
    vh = np.array([own_v[0], own_v[1], 0.0])
    vhn = np.linalg.norm(vh)
    u = vh / vhn
    along = a @ u
    allowed = (V_HOR - vhn) / horizon
    if along > allowed:
        a = a - u * (along - allowed)
    a[2] = np.clip(a[2], -(V_DOWN + own_v[2]) / horizon, (V_UP - own_v[2]) / horizon)
    hn = np.hypot(a[0], a[1])
    if hn > A_HOR:
        a[:2] *= A_HOR / hn
    a[2] = np.clip(a[2], -A_DOWN, A_UP)
    return a


# --- one probabilistic Lloyd iteration (benches/lloyd.rs): sample, nearest by cKDTree, update ---
def lloyd_setup(n, seed=1):
    rng = np.random.default_rng(seed)
    lo, hi = np.zeros(3), np.array([40.0, 30.0, 20.0])
    gens = lo + (hi - lo) * rng.random((n, 3))
    return rng, lo, hi, gens, np.ones(n)


def lloyd_step(rng, lo, hi, gens, counters, q, alpha1=0.5, beta1=0.0):
    samples = lo + (hi - lo) * rng.random((q, 3))
    _, idx = cKDTree(gens).query(samples)
    n = len(gens)
    cnt = np.bincount(idx, minlength=n)
    sums = np.stack([np.bincount(idx, weights=samples[:, a], minlength=n) for a in range(3)], axis=1)
    have = cnt > 0
    u = sums[have] / cnt[have, None]
    j = counters[have]
    w_old = (alpha1 * j + beta1) / (j + 1)
    w_new = ((1 - alpha1) * j + (1 - beta1)) / (j + 1)
    gens[have] = np.clip(w_old[:, None] * gens[have] + w_new[:, None] * u, lo, hi)
    counters[have] += 1


def main():
    t = median_time(control_step, number=2000)
    print(f"numpy control_step_3d_12n_10o: {t * 1e6:.1f} us")
    for n, q, number in [(12, 10_000, 200), (1000, 1_000_000, 1)]:
        state = lloyd_setup(n)
        for _ in range(3):
            lloyd_step(*state, q)
        t = median_time(lambda: lloyd_step(*state, q), number=number, repeat=7 if q < 100_000 else 5)
        unit = "ms"
        print(f"numpy/scipy lloyd step_{n}gen_{q // 1000}k_3d (cKDTree): {t * 1e3:.2f} {unit}")


if __name__ == "__main__":
    main()
