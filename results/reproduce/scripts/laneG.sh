source /work/scratch/lib.sh
cd /work/scratch
train rotated associated-points
pred rotated associated-points
echo LANE G DONE
