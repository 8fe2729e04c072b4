"""Train Cart's Seg-Net alone, with changed settings, and pair it with a trained run's Art-Net
and front classifier: a controlled comparison of Seg-Net settings (one Art-Net for all).

With ``stage_schedule = "concurrent"`` (the default recipe) Art-Net trains on the ground-truth
parts, so it does not depend on Seg-Net, and Seg-Net draws no random number from torch's
global generator after its initial weights. This script trains Seg-Net exactly as that
schedule's first process does (same initial weights for the same seed, one torch thread),
which is checked by comparing its first logged losses with the run's ``log.csv``. Usage::

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/cart_segnet_swap.py --run RUN \\
        --data out/cart-default/train.h5 --out RUN-seg7000 \\
        --override seg_train.steps=7000 --override seg_train.max_minutes=60

``--out`` becomes a checkpoint folder for ``cartbench predict --checkpoint``: the run's
``final`` with Seg-Net (and the settings in ``cart.pt``) replaced; ``cart.pt``'s training log
names the run it came from (``segnet_swap``). Seg-Net's progress is saved in ``--out``'s
``progress`` folder, so an interrupted run resumes where it stopped. Settings that change
Art-Net, the front classifier or the object frame are refused. Seg-Net beside another job
on a 2-core machine trains slower than in the recipe, so give a longer wall-clock cap
(``seg_train.max_minutes``): a stage stopped at its cap is not the planned one. The shared
machinery is ``cart_swap.py``.
"""

from cart_swap import run_script  # run as a script: benchmarks/ is on sys.path

if __name__ == "__main__":
    run_script("segnet", __doc__)
