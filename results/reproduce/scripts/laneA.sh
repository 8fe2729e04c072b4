source /work/scratch/lib.sh
cd /work/scratch
t=$(date +%s); $PY gen.py tables12 2; echo "GEN tables12 wall $(( $(date +%s)-t )) s"
touch $R/tables12.ready
train tables12 cart
train tables12 state-difference
train tables12 associated-points
waitfor $R/others.ready
train table3 cart
train figure7 cart
for m in cart cart-no-ttsa state-difference associated-points; do pred tables12 $m; done
for m in cart cart-no-ttsa; do pred figure7 $m; done
for m in cart cart-no-ttsa; do pred table3 $m; done
echo LANE A DONE
