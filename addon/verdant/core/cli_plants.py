# SPDX-License-Identifier: GPL-3.0-or-later
"""``bin/verdant plants ...``: list, show, query, graph and import (presentation layer)."""

from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path
from typing import Any

from . import plants
from .errors import UsageError
from .files import write_json


def _open(args: argparse.Namespace) -> plants.PlantDatabase:
    return plants.open_database(args.db)


def _report(args: argparse.Namespace, data: dict[str, Any]) -> None:
    if args.json:
        write_json(args.json, data)


def _cmd_list(args: argparse.Namespace) -> int:
    with _open(args) as db:
        answer = plants.list_species(db, args.form or None)
    _report(args, answer)
    for s in answer["species"]:
        print(f"{s['botanical_name']:34s} {s['common_name']:28s} {s['common_name_zh'] or '':8s} "
              f"{s['form']:11s} {s['height_m']:5.1f} m  zones {s['zones'][0]}-{s['zones'][1]}")
    print(f"{answer['count']} species in {answer['database']}")
    return 0


def _cmd_show(args: argparse.Namespace) -> int:
    with _open(args) as db:
        s = db.get_species(args.name)
        if s is None:
            raise UsageError(f"'{args.name}' is not in the plant database; `verdant plants list` "
                             "shows what is")
        data = s.as_dict()
        data["allometry"] = [a.__dict__ for a in db.allometry(s.botanical_name)]
        refs = db.references()
        data["references"] = {k: {"title": refs[k][0], "url": refs[k][1]} for k in s.sources}
    _report(args, data)
    for key, value in data.items():
        if key not in ("references", "allometry"):
            print(f"{key:18s} {value}")
    for fit in data["allometry"]:
        print(f"allometry          {fit['model']}: {fit['a']:.4g} x^{fit['b']:.3f} "
              f"(r2 {fit['r2']:.2f}, n {fit['n']}, {fit['source']})")
    for key, ref in data["references"].items():
        print(f"source {key:11s} {ref['title']}")
    return 0


def read_conditions(path: str | None) -> dict[str, Any]:
    """The plant conditions of a TOML file: a scene file's [plants] section, or the same keys
    at the top of a file of their own (the database key is the scene's business)."""
    if not path:
        return {}
    try:
        with open(path, "rb") as stream:
            raw = tomllib.load(stream)
    except tomllib.TOMLDecodeError as error:
        raise UsageError(f"conditions file {path} is not valid TOML: {error}") from None
    values = dict(raw.get("plants", raw))
    values.pop("database", None)
    return values


def _conditions(args: argparse.Namespace) -> tuple[plants.SiteConditions, plants.Rules]:
    values = read_conditions(args.conditions)
    flags = {"zone": args.zone, "light": args.light, "region": args.region,
             "water": args.water, "soil": args.soil, "ph": args.ph, "habitat": args.habitat,
             "max_height_m": args.max_height, "plants": args.plants,
             "diversity": args.diversity, "native_share": args.native_share,
             "budget": args.budget, "distribution": args.distribution}
    values.update({k: v for k, v in flags.items() if v is not None})
    for flag in ("drought", "flood", "salt"):
        if getattr(args, flag):
            values[flag] = True
    if args.form:
        values["forms"] = args.form
    return plants.conditions_from(values)


def _cmd_query(args: argparse.Namespace) -> int:
    site, rules = _conditions(args)
    with _open(args) as db:
        answer = plants.query(db, site, rules)
    _report(args, answer)
    shown = answer["species"][: args.top]
    for e in shown:
        print(f"{e['rank']:3d}. {e['score']:.3f}  {e['botanical_name']:32s} "
              f"{e['common_name']:26s} {e['form']:10s} {'native' if e['native'] else ''}")
    if len(answer["species"]) > len(shown):
        print(f"     ... {len(answer['species']) - len(shown)} more (--top N, or --json)")
    counts = answer["counts"]
    print(f"{counts['B_sg']} of {counts['species']} species suit the site "
          f"(B_s {counts['B_s']}, B_g {counts['B_g']}); {counts['G_sg']} communities: "
          + (", ".join(c["key"] for c in answer["communities"]) or "none"))
    if not answer["species"]:
        elim = answer["eliminated_by"]
        example = elim["examples"][0]["why"] if elim["examples"] else ""
        print(f"no species satisfies the conditions: the {elim['screen']} screen eliminated the "
              f"last {elim['candidates_before']} candidates (e.g. {example})")
    if "mix" in answer:
        mix = answer["mix"]
        print(f"mix of {mix['allocated']}/{mix['plants']} plants, cost {mix['total_cost']:g}:")
        for x in mix["species"]:
            print(f"  {x['count']:4d}  {x['botanical_name']:32s} {x['planting_size']}")
        for check in mix["checks"]:
            print(f"  [{'met' if check['met'] else 'NOT met'}] {check['rule']}")
        if mix["why_short"]:
            print(f"  {mix['why_short']}")
    return 0


def _cmd_graph(args: argparse.Namespace) -> int:
    with _open(args) as db:
        summary = plants.export_graph(db, args.out)
    _report(args, summary)
    print(f"{args.out}: {summary['nodes']} nodes, {summary['edges']} edges ("
          + ", ".join(f"{n} {t}" for t, n in summary["edge_types"].items()) + ")")
    return 0


def _cmd_import(args: argparse.Namespace) -> int:
    with _open(args) as db:
        report = plants.import_table(db, args.table, args.map, mode=args.mode,
                                     strict=args.strict, dry_run=args.dry_run)
    _report(args, report)
    for r in report["rejected"][: args.show]:
        print(f"{args.table}:{r['line']}: skipped: {r['reason']}", file=sys.stderr)
    if report["rejected_rows"] > args.show:
        print(f"... {report['rejected_rows'] - args.show} more skipped rows (--show N, or --json)",
              file=sys.stderr)
    by = ", ".join(f"{n} {k}" for k, n in report["rejections_by_reason"].items())
    what = (f"{len(report['merged'])} merged, {len(report['added'])} added"
            if report["target"] == "species" else
            f"{len({f['species'] for f in report['fits']})} species fitted")
    print(f"{report['rows']} rows: {report['accepted']} used ({what}), "
          f"{report['rejected_rows']} skipped{' (' + by + ')' if by else ''}"
          f"{'; dry run, nothing written' if report['dry_run'] else ''}")
    return 0


def add_parser(commands: argparse._SubParsersAction, common: argparse.ArgumentParser) -> None:
    db_parent = argparse.ArgumentParser(add_help=False, parents=[common])
    db_parent.add_argument("--db", metavar="FILE",
                           help=f"plant database (default: $VERDANT_PLANT_DB or "
                           f"{plants.default_path()}); created from the built-in catalogue "
                           "when missing")
    top = commands.add_parser(
        "plants", help="the plant knowledge network: list, show, query, graph, import",
        description="The plant database and selection of species and communities by site "
        "conditions and planting rules.")
    sub = top.add_subparsers(dest="plants_command", metavar="<plants command>")
    sub.required = True

    listing = sub.add_parser("list", parents=[db_parent], help="list the species")
    listing.add_argument("--form", action="append", choices=plants.FORMS,
                         help="only this growth form (repeatable)")
    listing.set_defaults(command_parser=listing, handler=_cmd_list)

    show = sub.add_parser("show", parents=[db_parent], help="every fact of one species")
    show.add_argument("name", help="botanical name or synonym")
    show.set_defaults(command_parser=show, handler=_cmd_show)

    q = sub.add_parser(
        "query", parents=[db_parent], help="rank species and communities for a site",
        description="Screen every species against the site, rank the candidates (B_sg = B_s U "
        "B_g) and the community templates, and compose a planting mix when --plants is given.")
    q.add_argument("--conditions", metavar="FILE",
                   help="TOML with the site conditions and rules (a scene's [plants] section "
                   "or the same keys at the top level); flags override it")
    q.add_argument("--zone", help="USDA hardiness zone, e.g. 9 or 8b")
    q.add_argument("--light", choices=plants.LIGHTS)
    q.add_argument("--region", help="region or group for native and invasive status: "
                   + ", ".join(list(plants.REGION_GROUPS) + list(plants.REGIONS)))
    q.add_argument("--form", action="append", choices=plants.FORMS,
                   help="only this growth form (repeatable)")
    q.add_argument("--water", help="hydrozone: VL, L, M, H or very-low, low, moderate, high")
    q.add_argument("--soil", choices=plants.SOILS)
    q.add_argument("--ph", type=float, help="soil pH")
    q.add_argument("--drought", action="store_true", help="the site is droughty")
    q.add_argument("--flood", action="store_true", help="the site floods at times")
    q.add_argument("--salt", action="store_true", help="salt spray or saline soil")
    q.add_argument("--habitat", choices=plants.HABITATS,
                   help="kind of planting; picks the community templates")
    q.add_argument("--max-height", type=float, metavar="M", help="mature height limit")
    q.add_argument("--plants", type=int, metavar="N", help="compose a mix of N plants")
    q.add_argument("--diversity", metavar="S-G-F",
                   help="largest species-genus-family shares in percent (default 10-20-30)")
    q.add_argument("--native-share", type=float, metavar="X", help="smallest native share 0..1")
    q.add_argument("--budget", type=float, help="largest mix cost (a 5 cm caliper tree = 1)")
    q.add_argument("--distribution", choices=("native", "any"),
                   help="native (default): species native to the region, and members of "
                   "fitting communities; any: no distribution screen")
    q.add_argument("--top", type=int, default=20, metavar="N",
                   help="species to print (default: %(default)s; --json has all)")
    q.set_defaults(command_parser=q, handler=_cmd_query)

    g = sub.add_parser("graph", parents=[db_parent], help="export the knowledge graph as GraphML")
    g.add_argument("--out", required=True, metavar="GRAPH.graphml")
    g.set_defaults(command_parser=g, handler=_cmd_graph)

    imp = sub.add_parser(
        "import", parents=[db_parent], help="import a CSV table through a column mapping",
        description="Import species facts (merged into known species, or added) or measured "
        "trees (fitted into allometry) from a CSV table. Bad rows are reported by line and "
        "skipped; the whole import is one transaction.")
    imp.add_argument("table", metavar="TABLE.csv")
    imp.add_argument("--map", required=True, metavar="MAPPING",
                     help="mapping TOML, or a shipped one: "
                     + ", ".join(sorted(p.stem for p in plants.MAPPINGS_DIR.glob("*.toml"))))
    imp.add_argument("--mode", choices=("merge", "add"), default="merge",
                     help="merge: fill facts of species already in the database; add: also add "
                     "new species (every required field must be mapped) (default: %(default)s)")
    imp.add_argument("--strict", action="store_true",
                     help="abort, writing nothing, at the first bad row")
    imp.add_argument("--dry-run", action="store_true", help="report only; write nothing")
    imp.add_argument("--show", type=int, default=20, metavar="N",
                     help="skipped rows to print (default: %(default)s; --json has all)")
    imp.set_defaults(command_parser=imp, handler=_cmd_import)
