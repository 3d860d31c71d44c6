"""Draw ``docs/learned-heatmap.png`` and the shipped model's ``milliego.loss.png``.

The heatmap is ``maps/heatmap_00039.png`` of the two commands of ``docs/learned.md``::

    mmphase simulate rec/ --scenario turn --seed 5
    mmphase heatmap rec/ --out maps/ --png 4

The loss curve is redrawn from the training history kept in the shipped model's card
(``src/mmphase/learned/model/milliego.card.json``; retraining the model is described in
``docs/learned.md``). Run from the repository's root::

    python docs/figures/learned.py [--out-dir DIR]

Without ``--out-dir`` the heatmap goes to ``docs/`` and the loss curve beside the model.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
import tempfile
from pathlib import Path

from mmphase.cli import main as mmphase
from mmphase.learned.card import loss_figure

REPO = Path(__file__).resolve().parents[2]
MODEL_DIR = REPO / "src" / "mmphase" / "learned" / "model"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out-dir", type=Path, default=None)
    args = p.parse_args(argv)
    heatmap_png = (args.out_dir or REPO / "docs") / "learned-heatmap.png"
    loss_png = (args.out_dir or MODEL_DIR) / "milliego.loss.png"
    heatmap_png.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        rec, maps = Path(tmp) / "rec", Path(tmp) / "maps"
        for step in (
            ["simulate", str(rec), "--scenario", "turn", "--seed", "5", "--quiet"],
            ["heatmap", str(rec), "--out", str(maps), "--png", "4"],
        ):
            status = mmphase(step)
            if status:
                return status
        shutil.copyfile(maps / "heatmap_00039.png", heatmap_png)
    card = json.loads((MODEL_DIR / "milliego.card.json").read_text(encoding="utf-8"))
    loss_figure(card["history"], loss_png, card["result"]["best_epoch"])
    print(f"wrote {heatmap_png} and {loss_png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
