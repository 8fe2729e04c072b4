source /work/scratch/lib.sh
cd /work/scratch
train tables12 associated-points
echo "LANE F TRAINED"
pred tables12 associated-points
pred transfer associated-points
echo LANE F DONE
