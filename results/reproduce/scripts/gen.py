# ruff: noqa: E501
"""Generate one reproduce data set into /work/repro/<set>/data exactly as `cartbench reproduce` would."""
if __name__ == "__main__":
    import sys
    import time

    from cartbench.reproduce import data_sets, generator_config
    from generators.pipeline import generate
    name, workers = sys.argv[1], int(sys.argv[2])
    ds = data_sets("default", [name], real_root="/work/shared/partnet-mobility-dev" if name == "transfer" else None)[0]
    t = time.time()
    generate(generator_config(ds), f"/work/repro/{name}/data", workers=workers, progress=False)
    print(f"GEN {name} {time.time()-t:.1f} s", flush=True)
