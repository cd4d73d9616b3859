"""The demonstration bags shipped in bags/: what they are and how to make them again.

`python -m apc_bridge ship --out bags` records every bag listed here (seeded: the same
episodes each time) and writes bags/bags.yaml, the manifest that the tests hold the bags to.
"""

import json
import logging
import pathlib
import shutil

import yaml

from .demo import record
from .envs import make_robot

log = logging.getLogger(__name__)

#: bag name -> (task family, robot options, episodes)
SHIPPED = {
    "pointmaze_top_left": ("pointmaze", {"goal": "top_left"}, 100),
    "pointmaze_top_right": ("pointmaze", {"goal": "top_right"}, 100),
    "pointmaze_bottom_left": ("pointmaze", {"goal": "bottom_left"}, 100),
    "pointmaze_bottom_right": ("pointmaze", {"goal": "bottom_right"}, 100),
    "franka_kitchen_slide_cabinet": ("franka_kitchen", {"task": "slide cabinet"}, 100),
    "franka_kitchen_light_switch": ("franka_kitchen", {"task": "light switch"}, 100),
    "car_racing": ("car_racing", {"track_seed": 0}, 10),
}

MANIFEST = "bags.yaml"


def ship(out: pathlib.Path, only: list[str] | None = None) -> dict:
    out.mkdir(parents=True, exist_ok=True)
    manifest_path = out / MANIFEST
    manifest = yaml.safe_load(manifest_path.read_text()) if manifest_path.exists() else {}
    manifest = manifest or {}
    for name, (family, options, episodes) in SHIPPED.items():
        if only and name not in only:
            continue
        path = out / name
        if path.exists():
            shutil.rmtree(path)
        robot = make_robot(family, seed=0, **options)
        summary = record(robot, path, episodes, seed=0)
        manifest[name] = {
            "task": family,
            "options": options,
            "episodes": episodes,
            "steps": summary["steps"],
            "messages": summary["messages"],
            "mean_return": round(summary["mean_return"], 3),
            "success_rate": round(summary["success_rate"], 3),
            "size_bytes": sum(f.stat().st_size for f in path.iterdir()),
        }
        log.info("%s: %s", name, json.dumps(manifest[name]))
    manifest_path.write_text(
        "# Written by `python -m apc_bridge ship --out bags`; the tests hold each bag to it.\n"
        + yaml.safe_dump(manifest, sort_keys=True)
    )
    return manifest
