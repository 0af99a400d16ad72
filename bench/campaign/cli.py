"""`bench campaign`: parse, check (bench.campaign.plan), run, print a summary."""

from __future__ import annotations

import sys
from pathlib import Path

from bench.console import add_verbosity


def register(sub) -> None:
    from bench.files import output_arg
    from bench.values import int_arg, number_arg
    p = sub.add_parser(
        "campaign", help="a scenario over an uncertainty box: pass rate, worst cases, falsification",
        description="Run SCENARIO at --samples seeded points of an uncertainty box (the "
                    "dissertation's Table 7.1 study) and write DIR/campaign.json, the sample table "
                    "(samples.parquet, samples.csv), plots and the worst runs; with --search, look "
                    "for the failing point nearest the nominal instead. Exit 0 when the pass rate "
                    "reaches --min-pass-rate (--search: when no failing point was found), 1 when "
                    "not, 2 for bad input.")
    p.add_argument("scenario", help="a built-in scenario name or a .toml path")
    p.add_argument("--samples", required=True, type=int_arg("--samples", low=1), metavar="N",
                   help="samples to run (with --search: the evaluation budget, at least 6)")
    p.add_argument("--uncertainty", default="table-7.1", metavar="table-7.1|FILE",
                   help="the box: the built-in table-7.1, or an uncertainty TOML file "
                        "(docs/campaign.md) (default %(default)s)")
    p.add_argument("--seed", type=int_arg("--seed", low=0, high=2**63 - 1), default=0,
                   help="sampling seed; also every run's scenario seed (default %(default)s)")
    p.add_argument("--out", required=True, type=output_arg("--out"), metavar="DIR",
                   help="the campaign folder: new, empty, or an earlier campaign's")
    p.add_argument("--engine", choices=("local", "ray"), default="local",
                   help="local: a process pool; ray: Ray, local or --address (default %(default)s)")
    p.add_argument("--workers", type=int_arg("--workers", low=1), default=None, metavar="W",
                   help="worker processes (default: the CPUs this process may use)")
    p.add_argument("--address", default=None, metavar="ADDR",
                   help="with --engine ray: the Ray cluster to join (default: a private local Ray "
                        "on 127.0.0.1)")
    p.add_argument("--search", action="store_true",
                   help="falsification: the smallest change within the box that fails the scenario "
                        "(scipy differential evolution); writes search.json, falsified.toml and its run")
    p.add_argument("--firmware", default=None, metavar="RUNG",
                   help="the rung every sample runs at (default: the scenario's [loop] rung, sil)")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="change the nominal scenario (repeatable), as for bench run")
    p.add_argument("--faults", action="append", default=[], metavar="FILE",
                   help="add the [[faults]] tables of another file (repeatable)")
    p.add_argument("--min-pass-rate", type=number_arg("--min-pass-rate", low=0.0, high=1.0),
                   default=None, metavar="R",
                   help="exit 1 when fewer than this fraction of samples pass (default 1: every one)")
    add_verbosity(p)
    p.set_defaults(func=cmd_campaign)


def cmd_campaign(args) -> int:
    import shutil
    from bench.campaign.plan import prepare, scratch_dir, with_scratch
    from bench.errors import UserInputError
    if args.search and args.min_pass_rate is not None:
        raise UserInputError("--min-pass-rate is for a campaign, not --search")
    plan = prepare(scenario=args.scenario, uncertainty=args.uncertainty, samples=args.samples,
                   seed=args.seed, out=args.out, sets=args.set, faults=args.faults,
                   firmware=args.firmware, engine=args.engine, workers=args.workers,
                   address=args.address, search=args.search)
    scratch = scratch_dir()
    try:
        plan = with_scratch(plan, scratch)
        if args.search:
            from bench.campaign.search import run_search
            return _print_search(run_search(plan), args.out)
        from bench.campaign.study import run_campaign
        result = run_campaign(plan)
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    rate = result["pass_rate"]
    need = 1.0 if args.min_pass_rate is None else args.min_pass_rate
    _print_campaign(result, args.out, need)
    return 0 if rate["value"] >= need else 1


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


def _print_campaign(r: dict, out: Path, need: float) -> None:
    rate = r["pass_rate"]
    print(f"{r['scenario']} @ {r['firmware']}, {r['uncertainty']['name']}, seed {r['seed']}: "
          f"{r['passed']} of {r['samples']} passed, pass rate {rate['value']:.4f} "
          f"(95 % interval {rate['low']:.4f}..{rate['high']:.4f}, Clopper-Pearson) "
          f"in {r['wall_s']:.1f} s on {r['workers']} {r['engine']} worker(s)")
    if (red := r["redrawn"])["draws_put_back"]:
        print(f"  {red['draws_put_back']} draws put back ({red['share_of_draws']:.1%} of all "
              f"draws, in {red['samples']} samples): {red['why']}")
    for name, w in r["worst"].items():
        print(f"  worst {name}: sample {w['sample']}, {_fmt(w['value'])} {w['unit']} "
              f"(limits {w['limits']}, margin {_fmt(w['margin'])})")
    for f in r["failure_reasons"][:3]:
        print(f"  {f['samples']} failed {', '.join(f['failed'])} (e.g. sample "
              f"{f['example_sample']}: {f['reason']})")
    if not r["worst_reproduced"]:
        print("bench: warning: a worst sample's rerun did not reproduce its row", file=sys.stderr)
    print(("PASSED" if rate["value"] >= need else "FAILED")
          + f": pass rate {rate['value']:.4f} (required {need:g})")
    print(f"campaign folder: {out}")


def _print_search(r: dict, out: Path) -> int:
    if not r["found"]:
        c = r["closest"]
        print(f"{r['scenario']}: no failing point in {r['evaluations']} evaluations of the "
              f"{r['uncertainty']['name']} box; the closest passed ({c['reason']})")
        print(f"search folder: {out}")
        return 0
    p = r["point"]
    print(f"{r['scenario']}: fails at {p['distance']:.3f} spreads from nominal (largest "
          f"{p['largest_spread']:.3f}) after {r['evaluations']} evaluations: {p['reason']}")
    for key, x in sorted(p["spreads_from_nominal"].items(), key=lambda kv: -abs(kv[1])):
        print(f"  {key:<16} {p['parameters'][key]:.6g}  ({x:+.3f} spread)")
    print(f"replay: bench run {out / r['scenario_file']} --out RUN_DIR"
          + ("" if r["replayed_fails"] else "  (warning: the replay passed)"))
    print(f"search folder: {out}")
    return 1
