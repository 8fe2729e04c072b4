# ruff: noqa: E501
"""Predict and score one method of one set exactly as `cartbench reproduce` would."""
if __name__ == "__main__":
    import sys
    import time
    from pathlib import Path

    from cartbench.reproduce import evaluate_methods
    ds, name = sys.argv[1], sys.argv[2]
    runs_of = "tables12" if ds == "transfer" else ds
    root = Path(f"/work/repro/{ds}")
    if True:
        from cartbench.reproduce import data_sets, generator_config
        from generators.pipeline import generate
        d = data_sets("default", [ds], real_root="/work/shared/partnet-mobility-dev" if ds == "transfer" else None)[0]
        files = generate(generator_config(d), root / "data", workers=1, progress=False).files
    t = time.time()
    evaluate_methods(root, files, [name], runs=Path(f"/work/repro/{runs_of}/runs"), progress=False)
    print(f"PRED {ds} {name} {time.time()-t:.1f} s", flush=True)
