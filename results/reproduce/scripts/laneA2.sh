source /work/scratch/lib.sh
cd /work/scratch
waitfor $R/tables12/runs/cart/final/meta.json; sleep 5
train tables12 state-difference
train tables12 associated-points
for m in cart cart-no-ttsa state-difference associated-points; do pred tables12 $m; done
for m in cart cart-no-ttsa state-difference associated-points; do pred transfer $m; done
train table3 cart
for m in cart cart-no-ttsa; do pred table3 $m; done
echo LANE A DONE
