"""The setpoints and their comparison (pure, stdlib only): pairing each replayed setpoint with the
recorded ones of the tick before, the same tick and the tick after, the difference statistics, the
tolerance verdict, and the distance the vehicle flew.
"""
import bisect
import math
from dataclasses import dataclass

ACCEL_ONLY = 0x0C3F


@dataclass
class Setpoint:
    tau_s: float
    mask: int
    acc_ned: tuple
    vel_ned: tuple


def percentile(xs, q):
    """Linear-interpolated percentile of a non-empty list, q in [0, 100]."""
    s = sorted(xs)
    if len(s) == 1:
        return s[0]
    pos = (len(s) - 1) * q / 100.0
    lo = int(math.floor(pos))
    hi = min(lo + 1, len(s) - 1)
    return s[lo] + (s[hi] - s[lo]) * (pos - lo)


def stats(xs):
    if not xs:
        return None
    return {"p50": percentile(xs, 50), "p95": percentile(xs, 95), "max": max(xs), "n": len(xs)}


def setpoint_diff(r, p):
    """Difference replayed - recorded of two setpoints of one kind: (norm, per axis) in m/s^2
    (accelerations) or m/s (the zero-velocity holds)."""
    a, b = (r.acc_ned, p.acc_ned) if r.mask == ACCEL_ONLY else (r.vel_ned, p.vel_ned)
    d = [y - x for x, y in zip(a, b)]
    return math.sqrt(sum(x * x for x in d)), d


def input_spans(setpoints, period_s, max_gap_s):
    """Sorted setpoints with the span of daemon time each one's inputs may come from: from the
    previous setpoint (a tick that runs late, e.g. a daemon that was not scheduled for a while,
    computes on whatever it has taken in by then) to its own time; at most max_gap_s long."""
    out = sorted(setpoints, key=lambda s: s.tau_s)
    prev = [s.tau_s - period_s for s in out[:1]] + [s.tau_s for s in out[:-1]]
    return out, [max(a, s.tau_s - max_gap_s) for a, s in zip(prev, out)]


# A tick-to-tick change of the acceleration this large is a switch of the law (the pigeon term's
# step at the detection range r_d, a field-of-view edge, the mixer handing the budget over): what
# side of it a tick falls on is decided by sub-millimetre differences of the inputs, and a 100 ms
# flip in one run may be absent from the other. Ticks this close to a switch of either run are
# not judged; more than MAX_SWITCH_EXCLUDED of them fails the replay.
SWITCH_JUMP_MPS2 = 4.0
SWITCH_TICKS = 4
MAX_SWITCH_EXCLUDED = 0.20


def switch_spans(seq, period_s):
    """Merged (from, to) daemon-clock spans within SWITCH_TICKS ticks of a switch of `seq`
    (sorted acceleration setpoints), and the number of switches."""
    spans, n = [], 0
    half = (SWITCH_TICKS + 0.5) * period_s
    for a, b in zip(seq, seq[1:]):
        if a.mask == b.mask == ACCEL_ONLY and math.dist(a.acc_ned, b.acc_ned) >= SWITCH_JUMP_MPS2:
            n += 1
            lo, hi = b.tau_s - half, b.tau_s + half
            if spans and lo <= spans[-1][1]:
                spans[-1][1] = max(spans[-1][1], hi)
            else:
                spans.append([lo, hi])
    return spans, n


def in_spans(spans, t):
    i = bisect.bisect_right([a for a, _ in spans], t) - 1
    return i >= 0 and t <= spans[i][1]


def compare(recorded, replayed, window, period_s, tol_p95, tol_max, min_coverage, max_gap_s=0.5,
            late_inputs=(), max_excluded=0.25):
    """Compares the replayed setpoints in window = (start, end) (daemon clock, s) with the recorded
    ones. Each setpoint stands for the span from the previous one to itself (one control period,
    longer after a stall); a replayed setpoint is paired with the recorded ones whose spans overlap
    its own, widened by half a period either side for time-stamp jitter -- on the tick grid the
    tick before, the same tick and the tick after (within 1.5 control periods) -- and its
    difference is the smallest over those (`diff_norm_mps2`, the pass metric: what neither a
    one-tick shift nor a late tick explains); for reference, also the difference to the nearest
    one in time (`nearest_diff_norm_mps2`).

    late_inputs: (recorded, replayed) daemon times of the input frames the replayed daemon took
    in. A replayed setpoint computed while one of them was more than half a period late is left
    out (counted in `late_input_excluded`); more than max_excluded of them fails the replay as too
    poorly timed to judge. Replayed setpoints within SWITCH_TICKS ticks of a switch of the law in
    either run are left out too (`switch_excluded`); more than MAX_SWITCH_EXCLUDED fails."""
    start, end = window
    slack = 0.5 * period_s
    # When some input was more than half a period late: the union of [recorded, replayed) times.
    late = []
    for a, b in sorted((a, b) for a, b in late_inputs if b - a > slack):
        if late and a <= late[-1][1]:
            late[-1][1] = max(late[-1][1], b)
        else:
            late.append([a, b])
    late_t = [a for a, _ in late]
    ref = sorted((s for s in recorded if start <= s.tau_s <= end), key=lambda s: s.tau_s)
    cand, cand_from = input_spans(recorded, period_s, max_gap_s)
    cand_t = [s.tau_s for s in cand]
    rep_all, rep_from = input_spans(replayed, period_s, max_gap_s)
    rep = [(s, a) for s, a in zip(rep_all, rep_from) if start <= s.tau_s <= end]
    ref_t = [s.tau_s for s in ref]
    rep_t = [s.tau_s for s, _ in rep]
    tick, nearest, axes, dts = [], [], ([], [], []), []
    kind_mismatch, unmatched = 0, 0
    stalls = sum(1 for s, a in rep if s.tau_s - a > 1.5 * period_s)
    worst = None
    excluded = 0
    rec_spans, rec_switches = switch_spans(cand, period_s)
    rep_spans, rep_switches = switch_spans(rep_all, period_s)
    switch_excluded = 0
    for p, p_from in rep:
        if in_spans(rec_spans, p.tau_s) or in_spans(rep_spans, p.tau_s):
            switch_excluded += 1
            continue
        # An input still on its way when the replayed daemon computed this one: it computed on a
        # mix of old and current inputs that the recording never had (the goal and neighbours
        # are carried on with their velocity, the own position is not). Not judged.
        i = bisect.bisect_right(late_t, p.tau_s) - 1
        if i >= 0 and p.tau_s < late[i][1]:
            excluded += 1
            continue
        # Recorded spans [cand_from, tau] overlapping [p_from - slack, p.tau + slack]; both ends
        # are sorted, so the overlap is one slice.
        lo = bisect.bisect_left(cand_t, p_from - slack)
        hi = bisect.bisect_right(cand_from, p.tau_s + slack)
        cands = [r for r in cand[lo:hi] if r.mask == p.mask]
        if not cands:
            if hi > lo:
                kind_mismatch += 1
            else:
                unmatched += 1
            continue
        near = min(cands, key=lambda r: abs(r.tau_s - p.tau_s))
        dts.append(abs(near.tau_s - p.tau_s))
        nearest.append(setpoint_diff(near, p)[0])
        (n, d), r = min(((setpoint_diff(r, p), r) for r in cands), key=lambda x: x[0][0])
        tick.append(n)
        for k in range(3):
            axes[k].append(abs(d[k]))
        if worst is None or n > worst["diff_mps2"]:
            worst = {"t_s": p.tau_s, "diff_mps2": n, "recorded_t_s": r.tau_s,
                     "recorded_ned": list(r.acc_ned), "replayed_ned": list(p.acc_ned)}
    # Coverage: the recorded setpoints that have a replayed one within a control period.
    covered = sum(1 for t in ref_t
                  if (i := bisect.bisect_left(rep_t, t - period_s)) < len(rep_t) and rep_t[i] <= t + period_s)
    coverage = covered / len(ref) if ref else 0.0
    failures = []
    if coverage < min_coverage:
        failures.append(f"only {covered} of {len(ref)} recorded setpoints have a replayed one within "
                        f"a control period ({coverage:.1%} < {min_coverage:.0%})")
    if excluded > max_excluded * max(len(rep), 1):
        failures.append(f"{excluded} of {len(rep)} replayed setpoints were computed while an input "
                        "was late: the replay's timing was too poor to judge")
    if switch_excluded > MAX_SWITCH_EXCLUDED * max(len(rep), 1):
        failures.append(f"{switch_excluded} of {len(rep)} replayed setpoints lie within {SWITCH_TICKS} "
                        f"ticks of a switch of the law (a jump of >= {SWITCH_JUMP_MPS2} m/s^2; "
                        f"{rec_switches} recorded, {rep_switches} replayed): more than "
                        f"{MAX_SWITCH_EXCLUDED:.0%}, too many to leave unjudged")
    if kind_mismatch > 0.01 * max(len(rep), 1):
        failures.append(f"{kind_mismatch} replayed setpoints of another kind than the recorded ones "
                        "(acceleration vs zero-velocity hold)")
    s = stats(tick)
    if s is None:
        failures.append("no setpoint compared")
    else:
        if s["p95"] > tol_p95:
            failures.append(f"p95 of the difference {s['p95']:.4f} m/s^2 > {tol_p95} m/s^2")
        if s["max"] > tol_max:
            failures.append(f"max of the difference {s['max']:.4f} m/s^2 > {tol_max} m/s^2 "
                            f"(at t = {worst['t_s']:.2f} s)")
    return {
        "recorded_in_window": len(ref),
        "replayed_in_window": len(rep),
        "compared": len(tick),
        "covered": covered,
        "coverage": coverage,
        "unmatched_replayed": unmatched,
        "kind_mismatch": kind_mismatch,
        "replay_stalls": stalls,
        "late_input_excluded": excluded,
        "switch_excluded": switch_excluded,
        "switches": {"recorded": rec_switches, "replayed": rep_switches},
        "identical_fraction": sum(1 for x in nearest if x <= 1e-3) / len(nearest) if nearest else 0.0,
        "diff_norm_mps2": s,
        "diff_abs_mps2": {ax: stats(v) for ax, v in zip(("north", "east", "down"), axes)},
        "nearest_diff_norm_mps2": stats(nearest),
        "nearest_time_offset_s": stats(dts),
        "worst": worst,
        "tolerance": {"p95_mps2": tol_p95, "max_mps2": tol_max, "min_coverage": min_coverage},
        "failures": failures,
        "passed": not failures,
    }


def travel(states, window):
    """Path length, displacement and height change of the daemon's own states (fleet NED)."""
    pts = [(m.x, m.y, m.z) for t, m in states if window[0] <= t <= window[1]]
    if len(pts) < 2:
        return {"path_m": 0.0, "displacement_m": 0.0, "climb_m": 0.0, "states": len(pts)}
    path = sum(math.dist(a, b) for a, b in zip(pts, pts[1:]))
    zs = [-p[2] for p in pts]
    return {"path_m": path, "displacement_m": math.dist(pts[0], pts[-1]),
            "height_range_m": [min(zs), max(zs)], "states": len(pts)}
