"""Soundness campaign: random interconnections attacked with independent checks.

Prints one row per category: cases tried, declined (clean HorizonError/NumericalError), errors,
entries of N checked against the independent truth and violations, undecided truth checks,
disagreements between the perron/bisection/lp methods, LP/GP solver failures, certificates the
truth proves false, verify() failures, accepted tampered certificates, closed-loop runs and
divergences (peak of p or w_hat above the a priori small-gain bound, or non-finite), the largest
peak/bound ratio seen (for ``jsr`` cases: the largest brute-force rho(Pi)^(1/k) over vertex
products up to period 12 at the certified end of the exact boundary, <= 1 when sound), and the
time spent.

    python benchmarks/soundness_campaign.py --cases 200 --workers 2

``--cases`` is per category. Exit code 0 when no violation was found, 1 otherwise. Every finding
names its case and seed; ``robust_oco_cert.selfcheck.run_case(CaseSpec(category, index, seed))``
reproduces it.
"""

from __future__ import annotations

import argparse
import json
import sys
from concurrent.futures import ProcessPoolExecutor

from robust_oco_cert.selfcheck import (
    ALL_CATEGORIES,
    CATEGORIES,
    CampaignOptions,
    CampaignReport,
    CaseResult,
    run_campaign,
)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", type=int, default=20, help="cases per category (default 20)")
    ap.add_argument("--workers", type=int, default=1,
                    help="processes (ProcessPoolExecutor); 1 = serial in this process")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--categories", default=",".join(CATEGORIES),
                    help=f"comma-separated subset of {','.join(ALL_CATEGORIES)} (default: all "
                         f"but the costly 'field')")
    ap.add_argument("--no-closed-loop", action="store_true", help="skip the closed-loop runs")
    ap.add_argument("--T", type=int, default=300, help="closed-loop horizon (steps)")
    ap.add_argument("--lp-solver", default=None, help="cvxpy solver of the lp method")
    ap.add_argument("--json", metavar="FILE", help="also write the full report as JSON")
    ap.add_argument("--figure", metavar="PNG", help="also plot the campaign (matplotlib, Agg)")
    ap.add_argument("--quiet", action="store_true", help="no per-case progress on stderr")
    ap.add_argument("--markdown", action="store_true", help="print the table as Markdown")
    ap.add_argument("--replot", metavar="JSON",
                    help="no campaign: print the table of a report saved with --json (and "
                         "plot it into --figure)")
    args = ap.parse_args(argv)
    if args.replot:
        with open(args.replot) as fh:
            saved = CampaignReport.from_dict(json.load(fh))
        print(saved.table(markdown=args.markdown))
        if args.figure:
            plot(saved, args.figure)
        return 0 if saved.ok else 1
    cats = tuple(c.strip() for c in args.categories.split(",") if c.strip())
    opts = CampaignOptions(closed_loop=not args.no_closed_loop, T=args.T,
                           lp_solver=args.lp_solver)
    total = args.cases * len(cats)
    done = [0]

    def progress(r: CaseResult) -> None:
        done[0] += 1
        if not args.quiet:
            print(f"\r{done[0]}/{total} cases", end="", file=sys.stderr, flush=True)

    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as ex:
            rep = run_campaign(args.cases, categories=cats, seed=args.seed, options=opts,
                               executor=ex, progress=progress)
    else:
        rep = run_campaign(args.cases, categories=cats, seed=args.seed, options=opts,
                           progress=progress)
    if not args.quiet:
        print(file=sys.stderr)
    print(f"soundness campaign: {args.cases} cases per category, seed {args.seed}, "
          f"{args.workers} worker(s), closed loop {'off' if args.no_closed_loop else 'on'} "
          f"(T = {args.T})")
    print(rep.table(markdown=args.markdown))
    declined = [r for r in rep.results if r.outcome == "declined"]
    if declined:
        kinds: dict[str, int] = {}
        for r in declined:
            key = r.detail.split(":")[0] + ": " + r.detail.split(":")[1].split(";")[0][:70]
            kinds[key] = kinds.get(key, 0) + 1
        print("declined (clean errors, not violations):")
        for k, v in sorted(kinds.items(), key=lambda kv: -kv[1]):
            print(f"  {v:5d}  {k}")
    lp = [f for f in rep.findings if "solver failure" in f]
    if lp:
        print(f"solver failures ({len(lp)}), e.g.: {lp[0][:200]}")
    bad = [f for f in rep.findings if "solver failure" not in f]
    if bad:
        print("FINDINGS:")
        for f in bad:
            print("  " + f)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rep.to_dict(), fh, indent=1)
    if args.figure:
        plot(rep, args.figure)
    return 0 if rep.ok else 1


def plot(rep: CampaignReport, path: str) -> None:
    """Three panels: outcomes per category, closed-loop peak/bound, certified vs top of bracket."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    cats = [c for c in ALL_CATEGORIES if any(r.spec.category == c for r in rep.results)]
    fig, ax = plt.subplots(1, 3, figsize=(15, 4.2))
    y = np.arange(len(cats))
    kinds = [("certified", "tab:green"), ("not certified", "tab:gray"),
             ("declined", "tab:orange"), ("error", "tab:red")]
    left = np.zeros(len(cats))
    for kind, color in kinds:
        n = np.array([sum(1 for r in rep.results if r.spec.category == c and (
            (r.outcome == kind) if kind in ("declined", "error") else
            (r.outcome == "checked" and (r.status == "certified") == (kind == "certified"))))
            for c in cats])
        ax[0].barh(y, n, left=left, color=color, label=kind)
        left += n
    ax[0].set_yticks(y, cats)
    ax[0].invert_yaxis()
    ax[0].set_xlabel("cases")
    ax[0].set_title("outcome per category")
    ax[0].legend(loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=4, fontsize=8)
    for i, c in enumerate(cats):
        rows = [r.worst_bound_ratio for r in rep.results
                if r.spec.category == c and r.cl_runs > 0 and r.worst_bound_ratio > 0]
        if rows:
            ax[1].scatter(rows, np.full(len(rows), i) + np.random.default_rng(i).uniform(
                -0.3, 0.3, len(rows)), s=6, alpha=0.5)
    ax[1].axvline(1.0, color="k", lw=1)
    ax[1].set_xscale("log")
    ax[1].set_yticks(y, cats)
    ax[1].invert_yaxis()
    ax[1].set_xlabel("largest peak / a priori small-gain bound, per case (line: bound)")
    tot = rep.summary()["total"]
    ax[1].set_title(f"closed loop: {tot['cl_runs']} runs, {tot['divergences']} diverged")
    ratio = [r.beta / r.beta_upper for r in rep.results
             if r.status == "certified" and np.isfinite(r.beta_upper) and r.beta_upper > 0]
    gap = np.maximum(1.0 - np.array(ratio), 1e-17)
    ax[2].hist(np.log10(gap), bins=40, color="tab:blue")
    ax[2].set_xlabel("log10(1 - beta_certified / beta_top)")
    ax[2].set_ylabel("cases")
    ax[2].set_title("width of the certified beta bracket")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


if __name__ == "__main__":
    sys.exit(main())
