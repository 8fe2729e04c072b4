source /work/scratch/lib.sh
cd /work/scratch
until grep -q "LANE A DONE" $R/logs/laneA2.out; do sleep 20; done
mkdir -p $R/unseeded_init
mv $R/tables12/runs/state-difference $R/unseeded_init/runs-state-difference
for s in tables12 transfer; do mkdir -p $R/unseeded_init/$s; mv $R/$s/predictions/state-difference.h5 $R/$s/reports/state-difference.json $R/unseeded_init/$s/; done
train tables12 state-difference
pred tables12 state-difference
pred transfer state-difference
echo LANE A3 DONE
