#!/usr/bin/env bash
# Regenerate the measured numbers and figures of the leader-follower pages:
#   docs/reproduction.md, docs/model-and-controller.md, docs/pso-and-tuning.md, docs/schemes.md,
#   docs/errata.md, and their images in docs/img/ (fig5.1*, fig5.2*, fig5.3-5.7*, pso-stability.png).
#
# Usage, from the repository root, with formationlab installed (pip install -e .):
#   bash docs/regenerate_lf.sh [STAGE ...]        STAGE: figures sweeps schemes swarm report (default: all)
# Environment: OUT (default runs/regenerate-lf) holds every run; JOBS (default 1: one run after the other)
# runs the seed sweeps in that many processes (each run is single-threaded).
# Time: about 35 min with JOBS=1 on a 2-core machine busy with other jobs (figures 6 min, sweeps 25 min,
# schemes and swarm 2 min, report 1 min); JOBS=2 on an idle machine roughly halves the sweeps.
# Output: the stages' tables and the report go to $OUT/*.txt as well as to the terminal.
#
# The runs are the docs' recipes:
#   figures  `formationlab run NAME` at the scenario's default seed (1), plots copied to docs/img/, and
#            `formationlab pso-stability --w 0.7298 --c1 2 --c2 2 --plot docs/img/pso-stability.png`
#   sweeps   reproduction.md: fig5.1a/b, fig5.2a/b, seeds 10-19;
#            pso-and-tuning.md §5: `formationlab compare figX --tuning fixed,literal,one-step,offline
#            --seeds 0-4` for fig5.3-5.7. The sweep runs each (scenario, mode, seed) exactly as `compare`
#            does (load_scenario with the override, then the run and its claims), but keeps every run's
#            result.npz so that the report can look inside the runs; the C5.1-4 and C5.2-5 reference runs
#            (same seed, same overrides) are taken from the same sweep instead of being simulated again.
#   schemes  schemes.md: the built-in check-path scenarios, the tree variants, the printed column, the
#            steady 0.33 rad/s turn, and the custom-tree example file of the page.
#   swarm    errata.md's last paragraph (from docs/swarm-control.md's recipes, only the variants it cites).
#   report   prints every number the pages quote (the pages are edited by hand from this output).
set -euo pipefail
{ # the whole script is one block, read before it runs (so editing the file meanwhile is safe)
cd "$(dirname "$0")/.."
OUT=${OUT:-runs/regenerate-lf}
JOBS=${JOBS:-1}
export COLUMNS=${COLUMNS:-160}  # wide enough for the tables of `run` and `compare`
STAGES=${*:-figures sweeps schemes swarm report}
mkdir -p "$OUT"
PY="$OUT/lf.py"

# ---------------------------------------------------------------------------------------------------
# The Python side, written to $OUT/lf.py: `python lf.py OUT s51 SEED`, `python lf.py OUT s52 MODE SEED`,
# `python lf.py OUT schemes`, `python lf.py OUT report`.
cat > "$PY" <<'EOF'
"""Sweep runs and the report for docs/regenerate_lf.sh."""

import sys
from pathlib import Path

import numpy as np

from formationlab import load_scenario
from formationlab.experiments.compare import aggregate
from formationlab.experiments.rundir import write_run
from formationlab.results.claims import evaluate_claims, loss_time
from formationlab.results.io import load_result, read_summary
from formationlab.results.summary import summarize
from formationlab.sim.simulation import Simulation

OUT = Path(sys.argv[1])
S51 = ("fig5.1a", "fig5.1b", "fig5.2a", "fig5.2b")
S52 = ("fig5.3", "fig5.4", "fig5.5", "fig5.6", "fig5.7")
MODES = ("fixed", "literal", "one-step", "offline")
SEEDS51 = range(10, 20)
SEEDS52 = range(0, 5)


def run_group(names, overrides, seed, folder):
    """formationlab.experiments.runner.run_scenario for each name, references from the same group."""
    done = {}
    for name in names:
        sc = load_scenario(name, overrides=overrides)
        result = Simulation(sc, seed).run()
        kept = {k: v for k, v in sc.overrides.items() if k != "name"}

        def reference(ref, kept=kept):
            if ref not in done:  # not in this group: simulate it as run_scenario would
                done[ref] = Simulation(load_scenario(ref, overrides=kept), seed).run()
            return done[ref]

        claims = evaluate_claims(result, list(sc.claims), reference)
        summary = summarize(result, claims)
        summary.update({"figure": sc.figure, "description": sc.description})
        summary["scheme"] = sc.formation.name
        summary["source"] = sc.source
        write_run(result, summary, folder(name), plots=False)
        done[name] = result


def cmd_s51(seed):
    run_group(S51, {}, int(seed), lambda n: OUT / "s51" / f"{n}-s{seed}")


def cmd_s52(mode, seed):
    run_group(S52, {"tuning.mode": mode}, int(seed), lambda n: OUT / "s52" / f"{n}-{mode}-s{seed}")


# --- report helpers --------------------------------------------------------------------------------
def rng_txt(vals, fmt="{:.3g}"):
    """median (min-max) of a list."""
    v = [x for x in vals if x is not None]
    if not v:
        return "n/a"
    med, lo, hi = np.median(v), min(v), max(v)
    return f"{fmt.format(med)} ({fmt.format(lo)}-{fmt.format(hi)})"


def steps_in(res, t0, t1):
    """Mask of the steps k (samples t_0 .. t_{T-2}) with t0 <= t_k < t1."""
    t = res.t[:-1]
    return (t >= t0) & (t < t1)


def span(res, mask2d):
    """First and last step time where a (T-1, N) mask is set."""
    k = np.flatnonzero(mask2d.any(axis=1))
    return (float(res.t[k[0]]), float(res.t[k[-1]])) if k.size else (None, None)


def viol(res):
    return ~(res["margin"][:-1, 1:] > 0)


def fb(res):
    return res["tune_fallback"][:, 1:]


def claims_of(summary):
    return {c["id"]: c["value"] for c in summary["claims"]}


def report_s51():
    print("\n## reproduction.md: fig5.1a/b, fig5.2a/b, seeds 10-19")
    loss = {}
    for name in S51:
        runs = [(load_result(OUT / "s51" / f"{name}-s{s}"), read_summary(OUT / "s51" / f"{name}-s{s}")) for s in SEEDS51]
        ids = [c["id"] for c in runs[0][1]["claims"]]
        print(f"\n{name}")
        for cid in ids:
            print(f"  {cid}: {rng_txt([claims_of(sm)[cid] for _, sm in runs], '{:.4g}')}")
        print("  settle time:", rng_txt([sm["settle_time"] for _, sm in runs], "{:.1f}"))
        print("  (2.18) violations per run:", sorted({sm["zero_dynamics_violations"] for _, sm in runs}))
        print("  runs passing every claim:", sum(all(c["passed"] for c in sm["claims"]) for _, sm in runs), "/", len(runs))
        print("  any command saturated:", any(bool(r["saturated"].any()) for r, _ in runs))
        loss[name] = [loss_time(r, 0.5) for r, _ in runs]
        print("  loss time (slot error > 0.5 m) [s]:", rng_txt(loss[name], "{:.1f}"))
    res = load_result(OUT / "seed1" / "fig5.1b")
    seg = res["segments"]
    edges = np.concatenate([[0.0], np.cumsum(seg[:, 0])])
    print("\nfig5.1b seed 1: min e_theta per follower in each sharp turn (+3 s):")
    for s in range(seg.shape[0]):
        if abs(seg[s, 2]) >= 0.5:
            m = (res.t >= edges[s]) & (res.t < edges[s + 1] + 3.0)
            print(f"  turn {edges[s]:.2f}-{edges[s + 1]:.2f} s:", np.round(res["errors"][m, 1:, 2].min(axis=0), 3))


def report_model():
    print("\n## model-and-controller.md")
    res = load_result(OUT / "seed1" / "fig5.1b")
    v = viol(res)
    print("fig5.1b seed 1: violating steps per follower", v.sum(axis=0).tolist(), "total", int(v.sum()))
    for j in range(v.shape[1]):
        if v[:, j].any():
            k = np.flatnonzero(v[:, j])
            print(f"  follower {j + 1}: violating steps start at {res.t[k[0]]:.2f} s ... {res.t[k[-1]]:.2f} s")
    sm = read_summary(OUT / "seed1" / "fig5.1a")
    print("fig5.1a seed 1 settle time", sm["settle_time"])
    from formationlab import Path as LPath, build_scheme, simulate_formation

    form = build_scheme("ml-line", 4)
    path = LPath(segments=[[10.0, 1.0, 0.0], [10.0, 1.0, 0.2], [10.0, 1.0, 0.0]])
    start = np.zeros((5, 3))
    start[1:, :2] = form.world_slots([0.0, 0.0, 0.0])[1:] + [-1.0, 0.5]
    start[1:, 2] = 0.2
    for dt in (0.1, 0.05, 0.025):
        out = []
        for integrator in ("zoh", "rk4"):
            r = simulate_formation(form, path, start, dt=dt, lam=(0.5, 0.5), integrator=integrator)
            designed = r["errors"][0, 1:, :2] * np.exp(-0.5 * r.t)[:, None, None]
            out.append(f"{np.abs(r['errors'][:, 1:, :2] - designed).max():.1e}")
        print(f"  dt {dt}: zoh {out[0]}, rk4 {out[1]}")


def report_errata():
    print("\n## errata.md E9")
    from formationlab.optim.pso import stability

    for w, c in [(-0.2, 2), (0.0, 2), (0.4, 2), (0.7298, 2), (0.9, 2), (0.7298, 1.49618)]:
        s = stability(w, c, c)
        print(f"  w={w} c={c}: order1 {s.order1_radius:.4g}, order2 {s.order2_radius:.4g}")


def report_seed1():
    print("\n## pso-and-tuning.md §4: seed 1, one-step")
    r = {n: load_result(OUT / "seed1" / n) for n in S52}
    sm = {n: read_summary(OUT / "seed1" / n) for n in S52}
    for n in S52:
        print(f"{n}: settle {sm[n]['settle_time']}, violations {sm[n]['zero_dynamics_violations']}, "
              f"fallbacks {sm[n]['tuning_fallbacks']}, claims {claims_of(sm[n])}")
    # fig5.3
    res, F = r["fig5.3"], fb(r["fig5.3"])
    print("fig5.3: fallback step span", span(res, F), "violation span", span(res, viol(res)),
          "violations at fallback steps", int((viol(res) & F).sum()), "of", int(viol(res).sum()))
    lam = res["lam"][:, 1:]
    print("  median lambda at fallback steps", np.round(np.median(lam[F], axis=0), 3))
    t_fb = span(res, F)[1] + res.dt  # the step after the last fallback
    m = steps_in(res, t_fb, 22)
    print(f"  lambda_x at the top (2) from {t_fb:.2f} s to 22 s: fraction", round(float((lam[m, :, 0] >= 2 - 1e-9).mean()), 3))
    lm = np.array(sm["fig5.3"]["lambda_mean"][1:])
    print("  lambda_mean per follower", np.round(lm, 2).tolist())
    m = steps_in(res, 25, 45)
    print("  25-45 s straight: median lambda_x per follower", np.round(np.median(lam[m, :, 0], axis=0), 3).tolist(),
          "fraction at 0.1:", np.round((lam[m, :, 0] <= 0.1 + 1e-9).mean(axis=0), 2).tolist(),
          "fraction at 2:", np.round((lam[m, :, 0] >= 2 - 1e-9).mean(axis=0), 2).tolist())
    # fig5.4
    res, F = r["fig5.4"], fb(r["fig5.4"])
    c = (res.t >= 45) & (res.t < 60)
    pe, eth = res.position_error[:, 1:], np.abs(res["errors"][:, 1:, 2])
    print("fig5.4: 45-60 s max position error per follower", np.round(pe[c].max(axis=0), 3).tolist(),
          "max |e_theta|", np.round(eth[c].max(axis=0), 3).tolist())
    d = np.hypot(*(res.poses[:, 3, :2] - res.poses[:, 4, :2]).T)
    k = int(np.argmin(np.where(c, d, np.inf)))
    print(f"  followers 3-4 closest in 45-60 s: {d[k]:.4f} m at {res.t[k]:.2f} s")
    cs = steps_in(res, 45, 60)
    print("  fallbacks in 45-60 s per follower", F[cs].sum(axis=0).tolist(), "in 0-30 s", int(F[steps_in(res, 0, 30)].sum()),
          "elsewhere", int(F.sum() - F[cs].sum() - F[steps_in(res, 0, 30)].sum()))
    sat = res["saturated"][:, 4, 0]
    print("  follower 4 speed clipped in 45-60 s: fraction", round(float(sat[cs].mean()), 3),
          "at v = 0:", round(float((res.commands[cs, 4, 0] == 0).mean()), 3))
    # fig5.5
    res, F, V = r["fig5.5"], fb(r["fig5.5"]), viol(r["fig5.5"])
    a = res.t >= 30
    print("fig5.5: max |e_theta| after 30 s per follower", np.round(np.abs(res["errors"][a, 1:, 2]).max(axis=0), 2).tolist())
    cs = steps_in(res, 45, 52.85 + 1e-9)
    print("  violations per follower", V.sum(axis=0).tolist(), "in the corner", V[cs].sum(axis=0).tolist(),
          "span", span(res, V))
    print("  fallbacks per follower", F.sum(axis=0).tolist(), "in 45-60 s", F[steps_in(res, 45, 60)].sum(axis=0).tolist(),
          "outside 45-60 s span", span(res, F & ~steps_in(res, 45, 60)[:, None]))
    for n in ("fig5.6", "fig5.7"):
        print(f"{n}: fallback span", span(r[n], fb(r[n])))


def s52_runs():
    runs = {}
    for n in S52:
        for m in MODES:
            for s in SEEDS52:
                d = OUT / "s52" / f"{n}-{m}-s{s}"
                runs[n, m, s] = (load_result(d), read_summary(d))
    return runs


def report_s52():
    print("\n## pso-and-tuning.md §5: compare, seeds 0-4")
    runs = s52_runs()
    agg = {}
    for n in S52:
        rows = []
        for m in MODES:
            for s in SEEDS52:
                sm = runs[n, m, s][1]
                rows.append({"variant": m, "seed": s, **{k: sm.get(k) for k in ("settle_time", "iae", "max_error_after_settle", "zero_dynamics_violations", "tuning_fallbacks")},
                             "claims_passed": sum(bool(c["passed"]) for c in sm["claims"]), "claims_total": len(sm["claims"])})
        print(f"\n**{n}**\n")
        print("| mode | settled | settle time [s] | IAE | max error after settle [m] | (2.18) violations | fallbacks | claims passed |")
        print("|---|---|---|---|---|---|---|---|")
        for a in aggregate(rows):
            agg[n, a["variant"]] = a
            print(f"| {a['variant']} | {a['settled']}/{a['runs']} | {a['settle_time_median']:.1f} | {a['iae_median']:.0f} | "
                  f"{a['max_error_after_settle_median']:.4f} | {a['zero_dynamics_violations']} | {a['tuning_fallbacks']} | "
                  f"{a['claims_passed']}/{a['claims_total']} |")
    print("\nper-run settle times:")
    for n in S52:
        for m in MODES:
            print(f"  {n} {m}:", [runs[n, m, s][1]["settle_time"] for s in SEEDS52])
    print("literal IAE median / other modes' medians:")
    for n in S52:
        print(f"  {n}:", [round(agg[n, "literal"]["iae_median"] / agg[n, m]["iae_median"], 2) for m in MODES if m != "literal"])
    print("lowest IAE / shortest settle per scenario:", {n: (min(MODES, key=lambda m: agg[n, m]["iae_median"]), min(MODES, key=lambda m: agg[n, m]["settle_time_median"])) for n in S52})
    print("fallbacks (5 runs) in 0-30 s / in 45-60 s / latest fallback step outside 45-60 s, per online mode:")
    for n in S52:
        for m in ("literal", "one-step"):
            g = c = 0
            late = 0.0
            for s in SEEDS52:
                res = runs[n, m, s][0]
                F = fb(res)
                g += int(F[steps_in(res, 0, 30)].sum())
                c += int(F[steps_in(res, 45, 60)].sum())
                lt = span(res, F & ~steps_in(res, 45, 60)[:, None])[1]
                late = max(late, lt or 0.0)
            tot = agg[n, m]["tuning_fallbacks"]
            print(f"  {n} {m}: {g} / {c} / {late:.2f} s; total {tot} = {100 * tot / (5 * 4 * 2800):.2f} % of follower-steps")
    print("(2.18) violations: per run; latest violating step; violations at non-fallback steps; in 45-60 s:")
    for n in S52:
        for m in MODES:
            per, late, nonfb, corner = [], 0.0, 0, 0
            for s in SEEDS52:
                res = runs[n, m, s][0]
                V = viol(res)
                per.append(int(V.sum()))
                late = max(late, span(res, V)[1] or 0.0)
                nonfb += int((V & ~fb(res)).sum())
                corner += int(V[steps_in(res, 45, 60)].sum())
            print(f"  {n} {m}: {per}; latest {late:.2f} s; non-fallback {nonfb}; 45-60 s {corner}")
    print("offline feasible per run:")
    for n in S52:
        print(f"  {n}:", [runs[n, 'offline', s][1]["offline_tuning"]["feasible"] for s in SEEDS52],
              "lambda", [np.round(runs[n, 'offline', s][1]["lambda_mean"][1], 3).tolist() for s in SEEDS52])
    print("claims per mode: passed/5 and value range over seeds 0-4:")
    for n in S52:
        for m in MODES:
            ids = [c["id"] for c in runs[n, m, 0][1]["claims"]]
            parts = []
            for cid in ids:
                cl = [next(c for c in runs[n, m, s][1]["claims"] if c["id"] == cid) for s in SEEDS52]
                vals = [c["value"] for c in cl if c["value"] is not None]
                parts.append(f"{cid} {sum(c['passed'] for c in cl)}/5 [{min(vals):.3g}, {max(vals):.3g}]")
            print(f"  {n} {m}: " + "; ".join(parts))
    print("fig5.4 literal: runs failing C5.2-2b and their settle times:",
          [(s, runs["fig5.4", "literal", s][1]["settle_time"]) for s in SEEDS52 if not next(c for c in runs["fig5.4", "literal", s][1]["claims"] if c["id"] == "C5.2-2b")["passed"]])


def cmd_schemes():
    """schemes.md: check-path runs (default seed 1), the printed column, the 0.33 rad/s turn."""
    from formationlab.control import steady_turn

    def min_sep(p):  # smallest distance between two followers, per sample
        d = p[:, 1:, None, :2] - p[:, None, 1:, :2]
        dist = np.hypot(d[..., 0], d[..., 1])
        n = dist.shape[1]
        dist[:, np.arange(n), np.arange(n)] = np.inf
        return dist.min(axis=(1, 2))

    print("\n## schemes.md: check path, followers' final distance from their slots [m]")
    cases = [(n, None) for n in ("sl-line-1", "sl-line-2", "sl-column-1", "sl-column-2", "ml-line", "ml-column",
                                 "line-left", "line-right", "wedge", "diamond")]
    cases += [("wedge", "wedge-tree"), ("diamond", "diamond-tree"), ("sl-column-1", "sl-column-1-printed")]
    for name, scheme in cases:
        sc = load_scenario(name, overrides={"formation.scheme": scheme} if scheme else {})
        r = Simulation(sc).run()
        print(f"  {scheme or name}: {r.slot_error()[-1, 1:].max():.2e}, final min separation {min_sep(r.poses[-1:])[0]:.3g}")
    sc = load_scenario("sl-column-1", overrides={"formation.scheme": "sl-column-1-printed",
                                                 "leader.segments": [[40.0, 1.0, 0.0]], "t_final": 40.0})
    r = Simulation(sc).run()
    print(f"  sl-column-1-printed, 40 s straight: min pairwise separation {min_sep(r.poses).min():.2g} m")
    print("steady left turn at 0.33 rad/s (wedge scenario, 10 s straight then 90 s turning):")
    for scheme in ("wedge", "wedge-tree"):
        sc = load_scenario("wedge", overrides={"formation.scheme": scheme, "t_final": 100.0,
                                               "leader.segments": [[10.0, 1.0, 0.0], [90.0, 1.0, 0.33]]})
        r = Simulation(sc).run()
        late = r.t >= 50.0
        e3 = np.abs(r["errors"][:, 3, 2])
        k = np.flatnonzero((e3 > 2.0) & (r.t >= 10.0))
        print(f"  {scheme}: min margin after 50 s {np.round(r['margin'][late, 1:].min(axis=0), 3).tolist()}, "
              f"F3 max |e_theta| {e3[r.t >= 10].max():.2f}, first |e_theta_3| > 2 rad at "
              f"{'never' if not k.size else f'{r.t[k[0]]:.1f} s'}")
    print("  sl-line-2 F4 at 0.3 rad/s:", steady_turn(1.0, 0.3, [1.0, 4.0, 1.0, 0.0]))


def cmd_report():
    report_s51()
    report_model()
    report_errata()
    report_seed1()
    report_s52()


if __name__ == "__main__":
    {"s51": cmd_s51, "s52": cmd_s52, "schemes": cmd_schemes, "report": cmd_report}[sys.argv[2]](*sys.argv[3:])
EOF

# ---------------------------------------------------------------------------------------------------
if [[ " $STAGES " == *" figures "* ]]; then
  # Default seed (1) of every scenario; fig5.3-5.7 in their default one-step mode.
  for name in fig5.1a fig5.1b fig5.2a fig5.2b fig5.3 fig5.4 fig5.5 fig5.6 fig5.7; do
    formationlab run "$name" --out "$OUT/seed1/$name" > "$OUT/seed1-$name.txt"
  done
  for f in fig5.1a-trajectories fig5.1b-trajectories fig5.1b-errors fig5.2a-trajectories \
           fig5.2b-trajectories fig5.3-trajectories fig5.3-errors fig5.3-lambda fig5.4-trajectories \
           fig5.4-errors fig5.4-lambda fig5.5-trajectories fig5.5-errors fig5.6-trajectories \
           fig5.6-errors fig5.7-trajectories fig5.7-errors; do
    cp "$OUT/seed1/${f%-*}/${f##*-}.png" "docs/img/$f.png"
  done
  formationlab pso-stability --w 0.7298 --c1 2 --c2 2 --plot docs/img/pso-stability.png \
    > "$OUT/pso-stability.txt"
fi

if [[ " $STAGES " == *" sweeps "* ]]; then
  # The longest groups first, so that JOBS processes finish together.
  {
    for mode in one-step literal offline fixed; do
      for seed in 0 1 2 3 4; do echo "s52 $mode $seed"; done
    done
    for seed in 10 11 12 13 14 15 16 17 18 19; do echo "s51 $seed"; done
  } | xargs -P "$JOBS" -L 1 python "$PY" "$OUT"
fi

if [[ " $STAGES " == *" schemes "* ]]; then
  python "$PY" "$OUT" schemes | tee "$OUT/schemes.txt"
  # The custom-tree example of schemes.md, taken from the page itself (its seed is the default, 0).
  awk '/^```toml$/{f=1; next} /^```$/{f=0} f' docs/schemes.md > "$OUT/my-tree.toml"
  formationlab run "$OUT/my-tree.toml" --check --no-plots --out "$OUT/my-tree" | tee "$OUT/my-tree.txt"
fi

if [[ " $STAGES " == *" swarm "* ]]; then
  # errata.md's last paragraph: the variants it cites from docs/swarm-control.md, seeds 0-9.
  formationlab compare fig5.8a --vary 'swarm.assignment="nearest"' --seeds 0-9 --out "$OUT/swarm-fig5.8a" \
    | tee "$OUT/swarm-fig5.8a.txt"
  for name in fig5.8c fig5.9c; do
    formationlab compare "$name" --vary 'swarm.bearing="relative","absolute"' --seeds 0-9 \
      --out "$OUT/swarm-$name" | tee "$OUT/swarm-$name.txt"
  done
fi

if [[ " $STAGES " == *" report "* ]]; then
  python "$PY" "$OUT" report | tee "$OUT/report.txt"
fi
exit 0
}
