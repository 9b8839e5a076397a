"""The main job's last step: write the result tables under ``results/``.

``make reproduce`` first builds every dataset (``python -m data_gen.build all``), then runs
``python -m zptlib.reproduce --preset <preset>``, which summarises what was built and, as the
modules land, evaluates the committed checkpoints into metric tables.
"""

from __future__ import annotations

import argparse
import json
import sys

from zptlib import REPO_ROOT
from zptlib.presets import PRESETS, preset_name

RESULTS = REPO_ROOT / "results"


def data_summary(preset: str) -> str:
    """Markdown table of every built dataset of a preset, from the manifests."""
    root = REPO_ROOT / "data" / preset
    rows = []
    for mpath in sorted(root.glob("*/manifest.json")):
        m = json.loads(mpath.read_text())
        counts = ", ".join(f"{k}={v}" for k, v in m.get("counts", {}).items() if not isinstance(v, (dict, list)))
        rows.append(f"| {m['set']} | {m['seed']} | {counts} | {m['disk_bytes'] / 1e6:.1f} MB | {m['source_hash']} |")
    if not rows:
        raise SystemExit(f"no dataset is built for preset {preset!r}: run `python -m data_gen.build all --preset {preset}`")
    versions = json.loads(next(root.glob("*/manifest.json")).read_text())["versions"]
    head = [
        f"# Data summary ({preset} preset)",
        "",
        "Written by `make reproduce` (`python -m zptlib.reproduce`) from the dataset manifests.",
        "",
        "| set | seed | counts | disk | source hash |",
        "|---|---|---|---|---|",
    ]
    tail = ["", "Package versions: " + ", ".join(f"{k} {v}" for k, v in versions.items()), ""]
    return "\n".join(head + rows + tail)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m zptlib.reproduce")
    parser.add_argument("--preset", choices=PRESETS, default=None)
    args = parser.parse_args(argv)
    preset = preset_name(args.preset)
    RESULTS.mkdir(exist_ok=True)
    out = RESULTS / "data_summary.md"
    out.write_text(data_summary(preset))
    print(f"[reproduce] wrote {out.relative_to(REPO_ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
