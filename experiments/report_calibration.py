"""The paper report's calibration, measured on simulated grids whose truth is known: how often each claim
is held at its null boundary (alone and as a family), how often each "detectable" cell's effect is found,
and how often each printed interval covers the truth (normal, skewed and bimodal returns).

    python experiments/report_calibration.py [--scale 1.0] [--out experiments/results/report_calibration.md]

Grids come from experiments/report_simulation.py (the tests' own), decided by paper_report.claim_decisions
and decide (the report's own code), with the report's 2,000 permutations unless a row says otherwise.
--scale multiplies every replicate count (the committed file: 1.0, on a shared 2-core CPU: minutes).
Where a row compares with the rule that came before (issue 39), that rule is re-implemented here, marked
"old", so that both are measured on the same grids.
"""
from __future__ import annotations

from pddpg_jax import guard  # first: a bad environment (MUJOCO_GL) is one line, not a traceback

import argparse
import datetime
import os
import sys
import time

import numpy as np
from scipy.stats import norm

import paper_report as pr
from pddpg_jax import stats
from report import COMMIT
from report_simulation import (EQUIVALENCE, EQUIVALENCE_TASKS, at_the_margins, decided, fall_of, only, share_of, shift_of,
                               simulated, spread_of, true_fall)

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "results", "report_calibration.md")
STRICT = pr.ALPHA / pr.FAMILY_SIZE


def chunked(make, grids: int, chunk: int, seed: int, perms: int = pr.PERMS, tasks=None) -> dict:
    """decided() over `grids` simulated grids, `chunk` at a time (memory), concatenated per claim."""
    out: dict = {}
    rng = np.random.default_rng(seed)
    for start in range(0, grids, chunk):
        scores = make(rng, min(chunk, grids - start))
        words = decided(only(tasks, scores) if tasks else scores, seed=int(rng.integers(1 << 30)), perms=perms)
        for k, (held, not_, p) in words.items():
            h, n, q = out.setdefault(k, ([], [], []))
            h.append(np.atleast_1d(held)), n.append(np.atleast_1d(not_)), q.append(np.atleast_1d(p))
    return {k: tuple(np.concatenate(v) for v in vals) for k, vals in out.items()}


def pct(x) -> str:
    return f"{100 * float(np.mean(x)):.1f}%"


def mc(rate: float, n: int) -> str:
    """'+- x' : one Monte-Carlo sd of a rate measured on n replicates, in points."""
    return f"+- {100 * np.sqrt(max(rate * (1 - rate), 1e-4) / n):.1f}"


def row(*cells) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


# --- null rates -------------------------------------------------------------------------------------

DIRECTIONAL = ("PDDPG learns faster than DDPG", "ant: DDPG's curve falls", "noise helps PDDPG",
               "PDDPG with its best noise is ahead of DDPG with its best noise on 8 of 10 tasks",
               "PDDPG with its best noise beats DDPG with its best noise, across tasks")


def directional_null(scale: float) -> list[str]:
    grids = int(400 * scale)
    words = chunked(lambda rng, g: simulated(rng, g), grids, 50, seed=100)
    keys = [k for k in words if k[0] in DIRECTIONAL]
    held = np.stack([words[k][0] for k in keys])
    lines = ["## Directional claims on null grids", "",
             f"{grids} grids without any effect (10 seeds, spread 0.3 of the span, a seed's variants correlated 0.3), "
             f"{pr.PERMS} permutations; held on at most 5% is the target.", "",
             "| claim | task | held | MC sd |", "|---|---|---|---|"]
    lines += [row(k[0], k[1], pct(h), mc(np.mean(h), grids)) for k, h in zip(keys, held)]
    anyone = held.any(0)
    return lines + [row("any of the 9 (the family)", "", pct(anyone), mc(np.mean(anyone), grids)), ""]


def old_holds(curves, even):
    """The old "PDDPG's curve holds": the cross-fitted drops' 95% t interval below the margin."""
    d, on_even, on_odd = pr.drops(curves, even)
    e = stats.t_interval(d.mean(-1), [(d, 1.0)])
    last = curves.shape[-1] - 1
    return (e.high < pr.MARGIN) & ~((on_even == last) | (on_odd == last)), e


def equivalence_at_margins(scale: float) -> list[str]:
    grids = int(1000 * scale)
    m = pr.MARGIN
    make = lambda rng, g: simulated(rng, g, sd=0.1, rho=0.0, effect=at_the_margins(), fall={"PDDPG": m},  # noqa: E731
                                    wobble=0.03, shape="peaked")
    words = chunked(make, grids, 100, seed=200, tasks=EQUIVALENCE_TASKS, perms=999)
    held = np.stack([words[k][0] for k in EQUIVALENCE])
    # the old rules, on the same kind of grids: each claim on its own 95% t interval
    rng = np.random.default_rng(201)
    old = []
    for _ in range(max(1, grids // 100)):
        s = make(rng, 100)
        held_old = []
        for t in ("reacher", "inverted_double_pendulum", "walker2d"):
            x, y = s.final[t][:, pr.row("PDDPG", "none")], s.final[t][:, pr.row("DDPG", "none")]
            e = stats.t_interval(x.mean(-1) - y.mean(-1), [(x, 1.0), (y, -1.0)])
            held_old.append((-m < e.low) & (e.high < m))
        even = np.arange(10) % 2 == 0
        for t in ("inverted_pendulum", "inverted_double_pendulum"):
            stack = s.final[t][:, [pr.row("PDDPG", n) for n in pr.NOISES]]
            x, y = pr.crossfit(stack[:, 1:], even)[0], stack[:, 0]
            held_old.append(stats.t_interval(x.mean(-1) - y.mean(-1), [(x, 1.0), (y, -1.0)]).high < m)
        held_old.append(old_holds(s.curves["ant"][:, pr.row("PDDPG", "none")], even)[0])
        old.append(np.stack(held_old))
    old = np.concatenate(old, 1)
    lines = ["## Equivalence claims at their null boundaries", "",
             f"{grids} grids with every equivalence claim false by a hair (PDDPG {m:g} of the span above DDPG on reacher, "
             f"inverted_double_pendulum and walker2d; every noise {m:g} above none on the pendulums; ant's PDDPG curve "
             f"falling {m:g} from a one-epoch peak; spread 0.1, wobble 0.03), 999 permutations for the directional "
             f"claims beside them. \"old\": each claim on its own 95% t interval (the cross-fitted gain, the "
             f"cross-fitted drop), as before issue 39.", "",
             "| claim | task | held | old rule | MC sd |", "|---|---|---|---|---|"]
    lines += [row(k[0], k[1], pct(h), pct(o), mc(np.mean(h), grids)) for k, h, o in zip(EQUIVALENCE, held, old)]
    lines.append(row("any of the six (the family)", "", pct(held.any(0)), pct(old.any(0)), mc(np.mean(held.any(0)), grids)))
    grids2 = int(2000 * scale)
    one = chunked(lambda rng, g: simulated(rng, g, sd=0.1, rho=0.0, effect=at_the_margins(one_noise=True)), grids2, 500,
                  seed=202, tasks=["inverted_pendulum"], perms=99)[("noise does not help PDDPG", "inverted_pendulum")][0]
    rng = np.random.default_rng(203)
    old_one = []
    for _ in range(max(1, grids2 // 500)):
        s = simulated(rng, 500, sd=0.1, rho=0.0, effect=at_the_margins(one_noise=True))
        stack = s.final["inverted_pendulum"][:, [pr.row("PDDPG", n) for n in pr.NOISES]]
        x, y = pr.crossfit(stack[:, 1:], np.arange(10) % 2 == 0)[0], stack[:, 0]
        old_one.append(stats.t_interval(x.mean(-1) - y.mean(-1), [(x, 1.0), (y, -1.0)]).high < m)
    lines += [row("noise does not help PDDPG, adaptive alone gaining the margin", "inverted_pendulum", pct(one),
                  pct(np.concatenate(old_one)), mc(np.mean(one), grids2)), ""]
    return lines


def ant_rule(scale: float) -> list[str]:
    grids, m = int(2000 * scale), pr.MARGIN
    lines = ["## Ant's fall", "",
             f"{grids} grids per shape (10 seeds, 20 logged points, spread 0.05 between runs, 0.03 between points), the "
             f"true fall D exactly {m:g}: flat (level, then down over the second half), peaked (up to a one-point peak "
             f"half-way, then down); and rising curves (up by 0.3 to the end, D = 0, wobble 0.01). \"old\": the drop "
             f"from the cross-fitted peak and its t interval.", "",
             "| curve | 'falls' held | 'holds' held | old 'holds' held | interval covers D | old interval covers | "
             "MC sd |", "|---|---|---|---|---|---|---|"]
    even = np.arange(10) % 2 == 0
    for shape, fall, wobble in (("flat", m, 0.03), ("peaked", m, 0.03), ("rising", 0.3, 0.01)):
        s = simulated(np.random.default_rng(300), grids, sd=0.05, wobble=wobble, fall={"DDPG": fall, "PDDPG": fall},
                      shape=shape)
        words = decided(only(["ant"], s), perms=99)
        curves = s.curves["ant"][:, pr.row("PDDPG", "none")]
        f = pr.fall(curves, even)
        truth = true_fall(shape, curves.shape[-1], fall)
        old_held, old_e = old_holds(curves, even)
        cover = np.mean((f.interval.low <= truth) & (truth <= f.interval.high))
        old_cover = np.mean((old_e.low <= truth) & (truth <= old_e.high))
        lines.append(row(f"{shape} (D = {truth:g})", pct(words[("ant: DDPG's curve falls", "ant")][0]),
                         pct(words[("ant: PDDPG's curve holds", "ant")][0]), pct(old_held), pct(cover), pct(old_cover),
                         mc(cover, grids)))
    return lines + ["", "On rising curves (D = 0) 'holds' is the right verdict and 'falls' should be not held: the old "
                        "rule called them unclear whenever a chosen peak was the last point.", ""]


# --- power: each "detectable" cell, simulated --------------------------------------------------------

def stated(claim: str, task: str) -> str:
    scores = simulated(np.random.default_rng(2), 2)
    return next(d for d in pr.claim_decisions(scores, perms=pr.PERMS) if d.claim.startswith(claim)
                and d.task == task).detectable


def detectable_rows(scale: float) -> list[str]:
    grids = int(800 * scale)
    lines = ["## The detectable column, simulated", "",
             f"Each claim's cell (10 seeds, at Holm's first step, {pr.ALPHA:g} / {pr.FAMILY_SIZE}, unless it says "
             f"otherwise) and the share of {grids} grids with exactly that effect (none elsewhere: no other claim "
             f"moves, so that Holm's first step is the one applied) on which the report holds the claim "
             f"({pr.PERMS} permutations). The cells of permutation tests come from {pr.GRIDS} simulated grids of "
             f"their own, the others from 10,000-20,000 draws. Target: 80% (\"8 of 10\": the share it states).", "",
             "| claim | stated | held | MC sd |", "|---|---|---|---|"]

    measured = []  # (held share, target) of each row

    def add(claim, task, text, make, tasks, key=None, target=0.8):
        words = chunked(make, grids, 100, seed=400, tasks=tasks)
        h = words[key or (claim, task)][0]
        measured.append((float(np.mean(h)), target))
        lines.append(row(f"{claim} ({task})", text, pct(h), mc(target, grids)))

    sd = 0.3  # simulated()'s spread of runs: a shift of s sd is s * sd of the span
    for claim, task, who in (
            # PDDPG's runs without noise only: its noisy runs left alone, so that no best-noise claim moves
            ("PDDPG learns faster than DDPG", "halfcheetah", lambda t, a, n: (a, n) == ("PDDPG", "none")),
            # both algorithms' noises: PDDPG's best noise v DDPG's stays level
            ("noise helps PDDPG", "walker2d", lambda t, a, n: n != "none")):
        text = stated(claim, task)
        shift = sd * shift_of(text)
        add(claim, task, text, lambda rng, g, s=shift, w=who, t=task: simulated(
            rng, g, rho=0.0, effect=lambda tt, a, n: s * (tt == t and w(tt, a, n))), [task])
    text = stated("ant: DDPG's curve falls", "ant")
    fall, spread = fall_of(text)
    add("ant: DDPG's curve falls", "ant", text, lambda rng, g: simulated(
        rng, g, sd=0.05, wobble=spread / np.sqrt(2), fall={"DDPG": fall}), ["ant"])
    eight = ("PDDPG with its best noise is ahead of DDPG with its best noise on 8 of 10 tasks", "all")
    text = stated(*eight)
    add(eight[0] + " (exactly 8, at 4 sd)", "all", text, lambda rng, g: simulated(
        rng, g, rho=0.0, effect=lambda t, a, n: -4.0 * sd * (a == "DDPG" and n != "none" and t not in ("hopper", "ant"))),
        None, key=eight, target=share_of(text))
    across = ("PDDPG with its best noise beats DDPG with its best noise, across tasks", "all")
    text = stated(*across)
    shift = sd * shift_of(text)
    add(across[0], "all", text, lambda rng, g: simulated(rng, g, rho=0.0,
                                                         effect=lambda t, a, n: -shift * (a == "DDPG" and n != "none")),
        None, key=across)
    for claim, task, drop in (("PDDPG's gain over DDPG is marginal", "reacher", False),
                              ("noise does not help PDDPG", "inverted_pendulum", False),
                              ("ant: PDDPG's curve holds", "ant", True)):
        text = stated(claim, task)
        spread = spread_of(text)
        make = ((lambda rng, g, s=spread: simulated(rng, g, sd=0.05, wobble=s / np.sqrt(2))) if drop else
                (lambda rng, g, s=spread: simulated(rng, g, sd=s, rho=0.0)))
        add(claim, task, text, make, [task])
    return lines + ["", "MC sd: of a share measured on that many grids at the target.", "", together(measured, grids), ""]


def together(measured: list[tuple[float, float]], grids: int) -> str:
    """Whether the rows' misses are Monte-Carlo error: their mean, and a chi-square of their deviations
    from the targets in units of the verification's own MC sd (the cells' own error, from their own
    simulations, only adds to the spread: so this p is if anything low)."""
    from scipy.stats import chi2
    at_80 = [h for h, t in measured if t == 0.8]
    z2 = sum((h - t) ** 2 / (t * (1 - t) / grids) for h, t in measured)
    return (f"Together: the {len(at_80)} rows at 80% are held on {100 * np.mean(at_80):.1f}% on average (MC sd "
            f"{100 * np.sqrt(0.16 / grids / len(at_80)):.1f}); the {len(measured)} rows' deviations from their "
            f"targets give chi-square {z2:.1f} on {len(measured)} df (p = {chi2.sf(z2, len(measured)):.2f}): "
            + ("as much as Monte-Carlo error alone gives." if chi2.sf(z2, len(measured)) >= 0.05 else
               "more than Monte-Carlo error alone gives: some cell is off."))


# --- coverage of printed intervals ------------------------------------------------------------------

def draws(kind: str, rng, shape):
    if kind == "normal":
        return rng.normal(3.0, 2.0, shape), 3.0, 3.0
    if kind == "lognormal":
        return rng.lognormal(0.0, 1.0, shape), float(np.exp(0.5)), 1.0
    x = np.where(rng.random(shape) < 0.2, rng.normal(0.0, 0.5, shape), rng.normal(3.0, 0.5, shape))
    from scipy.optimize import brentq
    median = brentq(lambda v: 0.2 * norm.cdf(v, 0, 0.5) + 0.8 * norm.cdf(v, 3, 0.5) - 0.5, -5, 10)
    return x, 2.4, median


def covers(e, truth) -> np.ndarray:
    return (e.low <= truth) & (truth <= e.high)


def iqm_cover(kind: str, rng, draws_: int, n: int, tasks: int = 1) -> float:
    """How often the printed IQM interval (stats.iqm_interval: plotting's summary.md for one task, paper_report's
    aggregate over tasks, stratified) covers the population's IQM: `tasks` strata of n runs, task t's returns
    offset by t / tasks of the returns' spread (the paper's tasks sit at different levels of their spans)."""
    from scipy.stats import trim_mean
    spread = {"normal": 2.0, "lognormal": 1.0, "bimodal": 1.5}[kind]
    offsets = spread * np.arange(tasks) / tasks
    big, _, _ = draws(kind, np.random.default_rng(501), (tasks, 400000 // tasks))
    truth = trim_mean((big + offsets[:, None]).ravel(), 0.25)
    hits = []
    for start in range(0, draws_, 200):
        m = min(200, draws_ - start)
        xs = [draws(kind, rng, (m, n))[0] + o for o in offsets]
        hits.append(covers(stats.iqm_interval(xs, seed=start), truth))
    return float(np.mean(np.concatenate(hits)))


def coverage_rows(scale: float) -> list[str]:
    n_draws, iqm_draws = int(20000 * scale), int(4000 * scale)
    lines = ["## Coverage of the printed 95% intervals", "",
             f"{n_draws} draws each (IQM: {iqm_draws} for one task, {iqm_draws // 4} over 10 tasks; {stats.REPS} "
             f"bootstrap replications); returns normal N(3, 2), lognormal(0, 1), bimodal (20% of seeds failing far "
             f"from the rest: N(0, 0.5) among N(3, 0.5)). Target: 95% +- 1.5. Where each is printed: the median "
             f"(plotting's summary.md, the laptop study, dmc_report, bench_peers), the IQM (summary.md; paper_report's "
             f"aggregate, over tasks), the difference of means (beside paper_report's equivalence claims: the "
             f"studentized permutation interval, measured as its test's acceptance of the truth, which is what the "
             f"interval is; Welch's t interval, no longer printed, is the one the claims' tests use); the mean's t "
             f"interval is no longer printed as a score's (its row says why).", "",
             "| interval | returns | 5 seeds | 6 seeds | 10 seeds |", "|---|---|---|---|---|"]
    rng = np.random.default_rng(500)
    for kind in ("normal", "lognormal", "bimodal"):
        cells = {k: [] for k in ("mean", "welch", "permutation", "median", "iqm", "iqm10")}
        for n in (5, 6, 10):
            x, mean_truth, median_truth = draws(kind, rng, (n_draws, n))
            y, _, _ = draws(kind, rng, (n_draws, n))
            cells["mean"].append(pct(covers(stats.t_interval(x.mean(-1), [(x, 1.0)]), mean_truth)))
            cells["welch"].append(pct(covers(stats.t_interval(x.mean(-1) - y.mean(-1), [(x, 1.0), (y, -1.0)]), 0.0)))
            cells["permutation"].append(pct(permutation_covers(x, y, 0.0)))
            low, high, note = stats.median_interval(np.sort(x, -1))
            cells["median"].append(pct((low <= median_truth) & (median_truth <= high)) + (" (the range)" if note else ""))
            cells["iqm"].append(pct(iqm_cover(kind, rng, iqm_draws, n)))
            cells["iqm10"].append(pct(iqm_cover(kind, rng, iqm_draws // 4, n, tasks=10)))
        lines += [row("mean, t (not printed)", kind, *cells["mean"]),
                  row("difference of means, Welch t (n v n; not printed: the equivalence claims' tests)", kind,
                      *cells["welch"]),
                  row("difference of means, studentized permutation (n v n; beside the equivalence claims)", kind,
                      *cells["permutation"]),
                  row("median, interpolated order statistics", kind, *cells["median"]),
                  row("IQM, widened bootstrap (one task)", kind, *cells["iqm"]),
                  row("IQM over 10 tasks, widened stratified bootstrap", kind, *cells["iqm10"])]
    # both difference intervals where the sides' spreads differ (the permutation test's exchangeability fails)
    welch, permutation = [], []
    for n in (5, 6, 10):
        x, y = rng.normal(0.0, 1.0, (n_draws, n)), rng.normal(0.0, 3.0, (n_draws, n))
        welch.append(pct(covers(stats.t_interval(x.mean(-1) - y.mean(-1), [(x, 1.0), (y, -1.0)]), 0.0)))
        permutation.append(pct(permutation_covers(x, y, 0.0)))
    lines += [row("difference of means, Welch t", "N(0, 1) v N(0, 3)", *welch),
              row("difference of means, studentized permutation", "N(0, 1) v N(0, 3)", *permutation)]
    # P(X > Y)'s score interval, and the descriptive interval beside a cross-fitted P
    cells = []
    for n in (5, 10):
        x = rng.normal(np.sqrt(2) * norm.ppf(0.76), 1, (n_draws // 4, n))
        y = rng.normal(0, 1, (n_draws // 4, n))
        low, high = stats.score_interval(stats._improvement(x, y), stats._hanley_mcneil(stats.THETAS, n, n))
        cells.append(pct((low <= 0.76) & (0.76 <= high)))
    lines.append(row("P(X > Y), score interval (truth 0.76; 5 v 5, -, 10 v 10)", "normal", cells[0], "-", cells[1]))
    stack = rng.normal(size=(n_draws // 4, 4, 10))  # none and 3 noises, no difference: the best noise's P is 0.5
    x = pr.crossfit(stack[:, 1:], np.arange(10) % 2 == 0)[0]
    low, high = stats.score_interval(stats._improvement(x, stack[:, 0]), stats._hanley_mcneil(stats.THETAS, 10, 10))
    lines.append(row("P(cross-fitted best noise > none), the descriptive interval (truth 0.5)", "normal", "-", "-",
                     pct((low <= 0.5) & (0.5 <= high))))
    return lines + ["", "No interval of a mean covers 95% on the bimodal returns at 10 seeds: 11% of 10-seed draws "
                        "hold no failing seed, and nothing in them shows the failures' share (the mean's t interval "
                        "covers 89% there, 1 - 0.8^10). So the reports give the median with its order-statistic "
                        "interval as a score (a 5-seed range covers 93.8% whatever the returns). The mean "
                        "differences beside the equivalence claims carry studentized permutation intervals: exact "
                        "where both sides share a shape (Welch's t over-covers on skewed and bimodal returns), "
                        "near Welch's where their spreads differ. The cross-fitted P's interval is printed as "
                        "descriptive.", ""]


def permutation_covers(x: np.ndarray, y: np.ndarray, truth: float, chunk: int = 500) -> np.ndarray:
    """Whether each draw's studentized permutation interval holds the truth: its test does not reject it
    (the interval is the set of shifts it does not reject; tests/test_stats.py checks the two agree)."""
    return np.concatenate([stats.permutation_p(x[i:i + chunk], y[i:i + chunk], truth) > 1 - stats.LEVEL
                           for i in range(0, len(x), chunk)])


def main(argv=None) -> int:
    p = guard.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--scale", type=float, default=1.0, help="multiplies every replicate count (default 1)")
    p.add_argument("--out", default=OUT, help=f"where the markdown goes (default {OUT})")
    args = p.parse_args(argv)
    if not args.scale > 0:
        print(f"error: --scale {args.scale}: must be above 0", file=sys.stderr)
        return 2
    start = time.time()
    now = datetime.datetime.now(datetime.timezone.utc)
    body = [*directional_null(args.scale), *equivalence_at_margins(args.scale), *ant_rule(args.scale),
            *detectable_rows(args.scale), *coverage_rows(args.scale)]
    lines = [f"# Report calibration: {now:%Y-%m-%d %H:%M} UTC, commit {COMMIT}", "machine: 2-core CPU (shared)",
             f"command: `python {' '.join(sys.argv)}` ({time.time() - start:.0f} s)", "",
             "What experiments/paper_report.py's claims and the reports' intervals do on simulated grids "
             "(experiments/report_simulation.py), measured by experiments/report_calibration.py; replicate counts "
             "in each section.", "", *body]
    with open(args.out, "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
