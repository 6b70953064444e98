"""The ``campaign`` command: sweeps of scenes (plan, run, slurm, summary, status, calibrate, wall-law, scaling)."""
from __future__ import annotations

from pathlib import Path

from .parser import Parser

#: the built-in campaigns (dem_cases/builtin/campaigns; tests/test_cli.py checks the list), named here
#: without importing dem_cases, which the command line's start-up does not pay for
BUILTIN_HELP = "a built-in campaign name (friction-angle, scaling) or a campaign TOML file"


def add_commands(commands: Parser) -> None:
    """Add the commands ``campaign`` and its subcommands to the top-level parser.

    Parameters
    ----------
    commands : Parser
        The top-level parser (after :meth:`Parser.add_commands`).
    """
    campaign = commands.add_command("campaign", "sweeps of scenes: plan, run, status")
    campaign.add_commands("campaign_command")
    plan = campaign.add_command("plan", "list the cases of a campaign with their cost before anything runs")
    plan.add_argument("file", help=BUILTIN_HELP)
    plan.set_defaults(func=_cmd_plan)
    run = campaign.add_command("run", "run the cases not done yet (verify per case)")
    run.add_argument("file", help=BUILTIN_HELP)
    run.add_argument("-o", "--output", required=True, help="campaign directory")
    run.add_argument("--jobs", type=int, default=None,
                     help="cases at a time (default: fill the machine's cores, one rank per case)")
    run.add_argument("--np", type=int, default=None,
                     help="MPI ranks per case (default: the cores the jobs leave, at least 1); jobs x np <= cores")
    run.set_defaults(func=_cmd_run)
    slurm = campaign.add_command("slurm", "write (and with --submit, sbatch) a SLURM job array of the cases")
    slurm.add_argument("file", help="a built-in campaign name or a campaign TOML file")
    slurm.add_argument("-o", "--output", required=True, help="campaign directory")
    slurm.add_argument("--np", type=int, default=1, help="MPI ranks (SLURM tasks) per case")
    slurm.add_argument("--partition", default=None)
    slurm.add_argument("--time", default=None, help="time limit per case, e.g. 02:00:00")
    slurm.add_argument("--submit", action="store_true", help="submit with sbatch")
    slurm.set_defaults(func=_cmd_slurm)
    summary = campaign.add_command("summary", "summary.h5 and the scaling figures of the done cases")
    summary.add_argument("directory")
    summary.set_defaults(func=_cmd_summary)
    status = campaign.add_command("status", "done / running / failed / pending cases of a campaign directory")
    status.add_argument("directory")
    status.set_defaults(func=_cmd_status)
    calibrate = campaign.add_command("calibrate", "one set of the theory's inputs fitted to every steady case "
                                                  "(calibration.json, calibration.md, figures)")
    calibrate.add_argument("directory")
    calibrate.add_argument("--fit", default="e,c",
                           help="inputs fitted as one value for all cases, of e, c, alpha, mu_w (default e,c; the "
                                "others keep each case's measured value)")
    calibrate.add_argument("--workers", type=int, default=None, help="processes solving cases (default: the cores)")
    calibrate.add_argument("--no-model-error", action="store_true",
                           help="fit no model error: the stated errors alone, the inputs' errors also scaled by "
                                "sqrt(chi2/dof)")
    calibrate.add_argument("-o", "--output", default=None, help="directory for the results (default: the campaign's)")
    calibrate.set_defaults(func=_cmd_calibrate)
    wall = campaign.add_command("wall-law", "one sidewall friction law fitted to every steady case, and each "
                                            "case's theory with it (campaign_wall_law.{json,md,png})")
    wall.add_argument("directory")
    wall.add_argument("-o", "--output", default=None, help="directory for the results (default: the campaign's)")
    wall.set_defaults(func=_cmd_wall_law)
    scaling = campaign.add_command("scaling", "the exponents of the numbers' growth with W, DEM against the theory with "
                                              "each case's and with one pooled mu_w (scaling.{json,md})")
    scaling.add_argument("directory")
    scaling.add_argument("-o", "--output", default=None, help="directory for the results (default: the campaign's)")
    scaling.set_defaults(func=_cmd_scaling)
    factors = campaign.add_command("factors", "what each axis does, one field at a time: DEM, theory and their "
                                              "agreement between cases that differ in it alone (factors.{json,md})")
    factors.add_argument("directory")
    factors.add_argument("-o", "--output", default=None, help="directory for the results (default: the campaign's)")
    factors.set_defaults(func=_cmd_factors)


def _cmd_plan(args) -> int:
    from analysis.campaigns.campaign import plan_rows
    from dem_cases.campaign import load_campaign

    campaign = load_campaign(args.file)
    rows = plan_rows(campaign)
    least, most = sum(r["atom_steps"] for r in rows), sum(r["max_atom_steps"] for r in rows)
    span = f"{least:.3e}" if most == least else f"{least:.3e} to {most:.3e}"
    print(f"campaign {campaign.name}: {len(rows)} cases, {span} atom-steps in all"
          + ("" if most == least else " (chunked: from the shortest steady window to numerics.max_flow_time)"))
    print(f"{'case directory':48s} {'particles':>9} {'steps':>10} {'at most':>10} {'atom-steps':>12} {'at most':>12}")
    for r in rows:
        print(f"{r['directory']:48s} {r['particles']:9d} {r['steps']:10d} {r['max_steps']:10d} {r['atom_steps']:12.3e} "
              f"{r['max_atom_steps']:12.3e}")
    return 0


def _print_status(result: dict) -> None:
    for directory, state in result["cases"].items():
        print(f"{directory:48s} {state['state']:8s} {state['reason'] or ''}")
    print(", ".join(f"{n} {k}" for k, n in sorted(result["counts"].items())))


def _cmd_run(args) -> int:
    from analysis.campaigns.campaign import run_campaign
    from dem_cases.campaign import campaign_text, load_campaign

    campaign = load_campaign(args.file)
    result = run_campaign(campaign, campaign_text(args.file), args.output, jobs=args.jobs, np_ranks=args.np)
    _print_status(result)
    if result["case_time_s"] > 0:
        print(f"campaign wall time {result['wall_time_s']:.0f} s for {result['case_time_s']:.0f} s of case time "
              f"({result['case_time_s'] / result['wall_time_s']:.2f}x; {result['layout']['jobs']} job(s) x "
              f"{result['layout']['np']} rank(s) on {result['layout']['cores']} cores)")
    return 0 if set(result["counts"]) <= {"done"} else 1


def _cmd_slurm(args) -> int:
    from analysis.campaigns.campaign import submit, write_slurm
    from dem_cases.campaign import campaign_text, load_campaign

    script = write_slurm(load_campaign(args.file), campaign_text(args.file), args.output, args.np,
                         args.partition, args.time)
    if script is None:
        print("every case is done: nothing to submit")
        return 0
    print(f"wrote {script}")
    if args.submit:
        print(f"submitted job {submit(script)}")
    return 0


def _cmd_summary(args) -> int:
    from analysis.campaigns.campaign import load_campaign_directory
    from analysis.campaigns.summary import summary_rows, write_summary

    campaign = load_campaign_directory(args.directory)
    written = write_summary(campaign, Path(args.directory))
    rows = summary_rows(campaign, Path(args.directory))

    def num(row, key):
        value = row.get(key)
        return float("nan") if value is None else value

    print(f"{'case':36s} {'holdup':>8} {'theory':>8} {'full':>8} {'q':>9} {'theory':>9} {'full':>9} {'mu_w eff':>8}")
    for r in rows:
        print(f"{r['label']:36s} {num(r, 'holdup'):8.3f} {num(r, 'analytical_holdup'):8.3f} {num(r, 'full_holdup'):8.3f} "
              f"{num(r, 'flow_rate'):9.3f} {num(r, 'analytical_q'):9.3f} {num(r, 'full_q'):9.3f} "
              f"{num(r, 'effective_wall_friction'):8.3f}")
    print(f"wrote {args.directory}/{{{','.join(written)}}}")
    return 0


def _cmd_calibrate(args) -> int:
    from analysis.campaigns.campaign import load_campaign_directory
    from analysis.studies.calibration import calibrate
    from analysis.studies.calibration_cases import campaign_cases, check_fit
    from analysis.studies.calibration_report import write_calibration
    from surfaceflow.infra.errors import check_positive_int

    fit = check_fit([name.strip() for name in args.fit.split(",")])
    if args.workers is not None:
        check_positive_int("workers", args.workers)
    campaign = load_campaign_directory(args.directory)
    cases, excluded = campaign_cases(campaign, Path(args.directory), fit)
    record = calibrate(cases, fit, args.workers, campaign.name, excluded, model_error=not args.no_model_error)
    output = args.output or args.directory
    written = write_calibration(record, output)
    for name, p in record.parameters.items():
        scaled = f" (scaled ± {p.stderr_scaled:.2g})" if p.stderr_scaled is not None else ""
        print(f"{name} = {p.value:.3f} " + (f"± {p.stderr:.2g}{scaled}" if p.stderr is not None
                                             else "(not constrained by the cases)")
              + (" on its bound" if p.at_bound else ""))
    for name, e in record.model_error.items():
        print(f"model error of {name}: {100 * e.value:.3g} % (68.3 % interval {100 * e.lower:.2g}-{100 * e.upper:.2g} %, "
              f"p of none = {e.p_zero:.2g})")
    if record.model_error_note:
        print(f"model error: {record.model_error_note}")
    print(f"{record.meaning}; {len(record.cases)} case(s), {len(record.excluded)} excluded; {record.message}; "
          f"{record.solves} full solutions in {record.wall_time_s:.1f} s")
    for t in record.trends:
        if t.significant:
            print(f"trend left over: DEM/theory {t.observable} changes by {t.change:+.3g} across the campaign's "
                  f"{t.variable}")
    print(f"wrote {output}/{{{','.join(written)}}}")
    return 0


def _cmd_wall_law(args) -> int:
    from analysis.campaigns.campaign import load_campaign_directory
    from analysis.studies.wall_law import campaign_wall_law, write_campaign_wall_law

    record = campaign_wall_law(load_campaign_directory(args.directory), Path(args.directory))
    output = args.output or args.directory
    written = write_campaign_wall_law(record, output)
    p = record.pooled
    print(f"one law for {len(record.cases)} case(s) ({len(record.excluded)} excluded): xi_0 = {p.xi_0:.3g} ± "
          f"{p.xi_0_stderr:.2g}, n = {p.n:.3g} ± {p.n_stderr:.2g}, chi2/dof = {p.chi2_per_dof:.3g}")
    for label, case in record.cases.items():
        agree = [sum(c.verdict == "agree" for c in side) for side in (case.constant, case.law)]
        print(f"  {label}: chi2/N under the pooled law {record.chi2_per_dof[label]:.3g}; agreements: constant mu_w "
              f"{agree[0]}, pooled law {agree[1]} of {len(case.constant)}")
    print(f"wrote {output}/{{{','.join(written)}}}")
    return 0


def _cmd_scaling(args) -> int:
    from analysis.markdown import fmt_pm
    from analysis.studies.scaling import exponent_rows, scaling_study, write_scaling

    record = scaling_study(args.directory)
    output = args.output or args.directory
    written = write_scaling(record, output)
    p = record.pooled_mu_w
    print(f"{len(record.cases)} case(s), {len(record.excluded)} excluded; pooled mu_w = "
          f"{fmt_pm(p.value, p.uncertainty)}")
    for k in record.observables:
        for v, e in exponent_rows(record, k):
            value = f"W^{fmt_pm(e.value, e.stderr, 3)}" if e.value is not None else e.message
            print(f"  {k:12s} {v:20s} W = {', '.join(f'{w:g}' for w in e.gaps):14s} {value}")
    print(f"wrote {output}/{{{','.join(written)}}}")
    return 0


def _cmd_status(args) -> int:
    from analysis.campaigns.campaign import load_campaign_directory, status

    _print_status(status(load_campaign_directory(args.directory), Path(args.directory)))
    return 0


def _cmd_factors(args) -> int:
    from analysis.markdown import fmt, fmt_pm
    from analysis.studies.factors import factors_study, write_factors

    record = factors_study(args.directory)
    output = args.output or args.directory
    written = write_factors(record, output)
    print(f"{len(record.cases)} case(s), {len(record.pairs)} pair(s), {len(record.excluded)} excluded")
    for p in record.pairs:
        q = {e.observable: e for e in p.effects}.get("flow_rate")
        if q is not None:
            print(f"  {p.field} {p.low} -> {p.high} ({p.cases[0]} -> {p.cases[1]}): q x{fmt(q.dem[0], 3)} in the DEM, "
                  f"x{fmt(q.theory[0], 3)} in the theory; agreement x{fmt_pm(*q.agreement, 3)}")
    print(f"wrote {output}/{{{','.join(written)}}}")
    return 0

