source /work/scratch/lib.sh
cd /work/scratch
mkdir -p $R/unseeded_init/tables12 $R/unseeded_init/transfer
[ -d $R/tables12/runs/ditto ] && [ ! -d $R/unseeded_init/runs-ditto ] && mv $R/tables12/runs/ditto $R/unseeded_init/runs-ditto
for s in tables12 transfer; do for f in $R/$s/predictions/ditto.h5 $R/$s/predictions/ditto.h5.latency.csv $R/$s/reports/ditto.json; do [ -f $f ] && mv $f $R/unseeded_init/$s/; done; done
train tables12 ditto
pred tables12 ditto
pred transfer ditto
train table3 ditto
pred table3 ditto
echo LANE C DONE
