source /work/scratch/lib.sh
cd /work/scratch
t=$(date +%s); $PY /work/scratch/gen.py rotated 1 > $R/logs/gen_rotated.log 2>&1; echo "GEN rotated rc=$? $(( $(date +%s)-t )) s"
train rotated cart
train rotated state-difference
train rotated associated-points
for m in cart cart-no-ttsa state-difference associated-points; do pred rotated $m; done
train rotated ditto
pred rotated ditto
echo LANE D DONE
