"""`python -m joshua.data verify|repair|upload <root>`: check, repair or finish uploading a dataset.

    verify <root>            list what is wrong (exit 1), or say it is clean (exit 0); changes nothing
    repair <root>            make it exactly its completed episodes (finish/undo an interrupted save,
                             remove partial and unreferenced files, fix the counts and stats)
    upload <root> <url> [--option key=value ...]
                             upload the completed episodes not yet on the remote (after a failed
                             upload), with the same identity check as the recorder

Meant for datasets copied off a crashed machine; the recorder repairs its own dataset on open.
"""

from __future__ import annotations

import argparse
import logging
import sys

from joshua.data.episodes import StorageError


def _print_report(report, verb: str) -> int:
    for action in report.actions:
        print(f"  did: {action}")
    for problem in report.problems:
        print(f"  problem: {problem}")
    state = "clean" if report.ok else f"{len(report.problems)} problem(s)"
    print(f"{report.root}: {report.format} dataset, {report.episodes} complete episode(s); {verb}: {state}")
    return 0 if report.ok else 1


def _upload(root: str, url: str, options: list[str], retries: int) -> int:
    from pathlib import Path

    from joshua.data.repair import detect_format, verify
    from joshua.data.storage import RemoteStore, Uploader, storage_options
    from joshua.data.writers.lerobot import LeRobotWriter

    report = verify(root, load=False)
    if not report.ok:
        print(f"{root} needs `python -m joshua.data repair {root}` first:", *report.problems, sep="\n  ")
        return 1
    pairs = dict(item.split("=", 1) for item in options)
    store = RemoteStore(url, storage_options(pairs), attempts=retries)
    lerobot = detect_format(Path(root)) == "lerobot"
    uploader = Uploader(
        root,
        store,
        order=LeRobotWriter.upload_order if lerobot else sorted,
        exclude=LeRobotWriter.is_temporary if lerobot else None,
        mutable=LeRobotWriter.is_mutable if lerobot else None,
    )
    episodes = list(range(report.episodes))
    uploader.upload_now(episodes)
    print(f"{root}: {report.episodes} episode(s) complete on {url}")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m joshua.data", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", required=True)
    for name in ("verify", "repair"):
        sub.add_parser(name).add_argument("root")
    up = sub.add_parser("upload")
    up.add_argument("root")
    up.add_argument("url")
    up.add_argument("--option", action="append", default=[], help="fsspec option key=value (dotted keys nest)")
    up.add_argument("--retries", type=int, default=5)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(message)s")
    from joshua.data.repair import repair, verify

    try:
        if args.command == "verify":
            return _print_report(verify(args.root), "verify")
        if args.command == "repair":
            return _print_report(repair(args.root), "after repair")
        return _upload(args.root, args.url, args.option, args.retries)
    except StorageError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
