"""``cartbench export-urdf PRED --data FILE --sample ID --out DIR``: a predicted digital twin."""

from __future__ import annotations

import argparse

from cartbench.cli.options import add_sample_option

NAME = "export-urdf"
HELP = ("write one sample's predicted articulation as a URDF: a convex mesh per predicted part, "
        "the predicted joint of each commanded part (cartbench/twin.py)")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("pred", help="prediction file")
    p.add_argument("--data", required=True, help="the data file it answers (public or full)")
    add_sample_option(p)
    p.add_argument("--out", required=True, help="folder for the URDF, meshes/ and twin.json")
    p.add_argument("--check", action="store_true",
                   help="drive the joints by the predicted motions in PyBullet and print how "
                        "far the moved parts are from the predicted manipulated cloud (D)")


def run(args: argparse.Namespace) -> int:
    from cartbench.twin import check_twin, export_urdf

    export = export_urdf(args.pred, args.data, args.sample, args.out)
    print(f"wrote {export.urdf} ({len(export.joints)} joint(s)) and {export.manifest}")
    for j in export.joints:
        unit = "rad" if j.joint_type == "revolute" else "D"
        print(f"  {j.name}: {j.joint_type}, part {j.part_id}, command {j.command_index} to "
              f"T_{j.target_node}, motion {j.motion:.4f} {unit}")
    if args.check:
        for name, err in check_twin(export).items():
            print(f"  PyBullet {name}: moved points vs predicted manipulated cloud: "
                  f"max {err:.5f} D")
    return 0
