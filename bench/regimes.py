"""A scoreboard per generated-world regime from a coverage campaign's ``trials.jsonl``.

    python bench/regimes.py docs/generated/trials.jsonl > docs/generated/regimes.md

A regime is a world name's prefix (``gen-clutter:7`` is ``gen-clutter``). For each
regime and controller: the mean and least ``swept_pct``, the mean ``limit_pct`` (what a
body this wide at the base's top speed could sweep in the time) and the mean share of it
reached, contacts, the trials more than 5 s without progress (controllers that report
it), the share of time in ``TRANSFER`` and the floor reported unreachable.
"""

from __future__ import annotations

import json
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np

STUCK_S = 5.0


def regime(world: str) -> str:
    return world.split(":", 1)[0] if ":" in world else "shipped"


def rows(results: list[dict]) -> list[str]:
    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in results:
        who = r.get("controller") or f"sweep:{r['preset']}"
        who = who.rpartition(":")[2] if ".py:" in who else who  # a plug-in by its class
        if not r.get("failed"):
            groups[(regime(r["world"]), who)].append(r)
    out = ["| regime | controller | trials | swept mean | swept min | limit mean | of limit "
           "| contacts (trials) | > 5 s without progress | transfer % | unreachable m² |",
           "|---|---|---|---|---|---|---|---|---|---|---|"]
    for (name, controller), group in sorted(groups.items()):
        swept = np.array([r["swept_pct"] for r in group])
        limit = np.array([r.get("limit_pct", 100.0) for r in group])
        contacts = [r["contacts"] for r in group]
        reported = [r for r in group if "no_progress_max_s" in r]
        stuck = sum(r["no_progress_max_s"] > STUCK_S for r in reported)
        transfer = [r["transfer_pct"] for r in group if "transfer_pct" in r
                    and "TRANSFER" in r.get("controller_states_s", {})]
        unreach = [r["unreachable_m2"] for r in group if "unreachable_m2" in r]
        out.append(
            f"| {name} | {controller} | {len(group)} | {swept.mean():.1f} | {swept.min():.1f} "
            f"| {limit.mean():.1f} | {100 * np.mean(swept / limit):.1f} % "
            f"| {sum(contacts)} ({sum(c > 0 for c in contacts)}) "
            f"| {f'{stuck} of {len(reported)}' if reported else '-'} "
            f"| {f'{np.mean(transfer):.1f}' if transfer else '-'} "
            f"| {f'{np.mean(unreach):.2f}' if unreach else '-'} |")
    return out


def main(path: str) -> int:
    results = [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]
    print("# Coverage by generated-world regime\n")
    print(f"{len(results)} trials of 180 s from `{path}`, one per world and controller, "
          "every controller on the same worlds and seeds. Regimes and their distributions: "
          "`shared/world_gen.py` and `shared/world_regimes.py`.\n")
    print("\n".join(rows(results)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1]))
