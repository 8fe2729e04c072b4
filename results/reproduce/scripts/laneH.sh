source /work/scratch/lib.sh
cd /work/scratch
pred tables12 associated-points
pred transfer associated-points
pred rotated associated-points
echo LANE H DONE
