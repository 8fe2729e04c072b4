source /work/scratch/lib.sh
cd /work/scratch
waitfor $R/tables12.ready
for s in table3 figure7 transfer; do t=$(date +%s); $PY gen.py $s 1; echo "GEN $s wall $(( $(date +%s)-t )) s"; done
touch $R/others.ready
train tables12 ditto
train tables12 ancsh
train table3 ditto
for m in ancsh ditto; do pred tables12 $m; done
pred table3 ditto
waitfor $R/tables12/runs/associated-points/final/meta.json
for m in cart cart-no-ttsa state-difference associated-points ancsh ditto; do pred transfer $m; done
echo LANE B DONE
