set -u
export OMP_NUM_THREADS=1
CB=/work/main/.venv/bin/cartbench
PY=/work/main/.venv/bin/python
R=/work/repro
train() { # set method
  local s=$1 m=$2 extra=()
  [ -f $R/$s/runs/$m/final/meta.json ] && { echo "TRAINED $s $m"; return; }
  case $m in state-difference|associated-points) extra=(--set "segnet_from=\"$R/$s/runs/cart\"");; esac
  local res=(); [ -f $R/$s/runs/$m/run.json ] && res=(--resume)
  local t=$(date +%s)
  /usr/bin/time -v $CB train --method $m --data $R/$s/data/train.h5 --val $R/$s/data/val.h5 --out $R/$s/runs/$m --set 'recipe="default"' "${extra[@]}" "${res[@]}" --no-progress > $R/logs/train_${s}_$m.log 2>&1
  echo "TRAIN $s $m rc=$? $(( $(date +%s)-t )) s $(grep 'Maximum resident' $R/logs/train_${s}_$m.log)"
}
pred() { local t=$(date +%s); $PY /work/scratch/pred.py $1 $2 > $R/logs/pred_$1_$2.log 2>&1; echo "PRED $1 $2 rc=$? $(( $(date +%s)-t )) s"; }
waitfor() { while [ ! -f "$1" ]; do sleep 20; done; }
