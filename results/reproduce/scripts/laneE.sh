source /work/scratch/lib.sh
cd /work/scratch
until grep -q "LANE C DONE" $R/logs/laneC.out; do sleep 20; done
until [ -f $R/rotated/runs/cart/final/meta.json ]; do sleep 20; done
train rotated ancsh
pred rotated ancsh
echo LANE E DONE
