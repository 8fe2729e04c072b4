# ruff: noqa: E501
"""The last stage of `cartbench reproduce` over the finished sets: score each method's
predictions, write <set>/tables.txt, the paper layout and the beyond-paper tables."""
if __name__ == "__main__":
    import time
    from pathlib import Path

    from cartbench import reproduce as rp
    from generators.pipeline import generate
    t0 = time.time()
    out = Path("/work/repro")
    real = "/work/shared/partnet-mobility-dev"
    methods = {"tables12": rp.TABLES12_METHODS, "table3": rp.TABLE3_METHODS,
               "figure7": rp.FIGURE7_METHODS, "rotated": rp.TABLES12_METHODS,
               "transfer": rp.TABLES12_METHODS}
    reports = {}
    for ds in rp.data_sets("default", list(methods), real_root=real):
        root = out / ds.name
        files = generate(rp.generator_config(ds), root / "data", workers=1, progress=False).files
        runs = out / (ds.runs_of or ds.name) / "runs"
        results = rp.evaluate_methods(root, files, methods[ds.name], runs=runs, progress=False)
        (root / "tables.txt").write_text(rp.render_tables(results))
        if ds.real_root:
            print(rp.write_by_object(root, files["test_private"], results))
        reports[ds.name] = {m: rp._read_report(root / "reports" / f"{m}.json") for m in methods[ds.name]}
    print(rp.write_paper_layout(out, reports))
    print(rp.write_beyond_paper(out, reports))
    print(f"ASSEMBLE {time.time() - t0:.1f} s")
