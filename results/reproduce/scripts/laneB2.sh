source /work/scratch/lib.sh
cd /work/scratch
waitfor $R/tables12/runs/ditto/final/meta.json; sleep 5
train tables12 ancsh
for m in ancsh ditto; do pred tables12 $m; done
for m in ancsh ditto; do pred transfer $m; done
train figure7 cart
for m in cart cart-no-ttsa; do pred figure7 $m; done
echo LANE B DONE
