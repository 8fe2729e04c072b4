"""Train Cart's Art-Net alone, with changed settings, and pair it with a trained run's Seg-Net
and front classifier: a controlled comparison of Art-Net settings (one Seg-Net for all).

With ``stage_schedule = "concurrent"`` (the default recipe) Art-Net trains on the ground-truth
parts, so it does not depend on Seg-Net; this script trains it exactly as that schedule's
second process does (same initial weights for the same seed, one torch thread), which is
checked by comparing its first logged losses with the run's ``log.csv``. Usage::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/cart_artnet_swap.py --run RUN \\
        --data out/cart-default/train.h5 --out RUN-columns \\
        --override art_balance='"columns"' [--override seed=2]

``--out`` becomes a checkpoint folder for ``cartbench predict --checkpoint``: the run's
``final`` with Art-Net (and the settings in ``cart.pt``) replaced; ``cart.pt``'s training log
names the run it came from (``artnet_swap``). Art-Net's progress is saved in ``--out``'s
``progress`` folder, so an interrupted run resumes where it stopped. Settings that change
Seg-Net, the front classifier, Art-Net's frame or the parts it trains on are refused. Two of
these at once on a 2-core machine train slower than Art-Net beside Seg-Net, so give a longer
wall-clock cap (``--override art_train.max_minutes=60``): a stage stopped at its cap is not
the planned one. The shared machinery is ``cart_swap.py``.
"""

from cart_swap import run_script  # run as a script: benchmarks/ is on sys.path

if __name__ == "__main__":
    run_script("artnet", __doc__)
