#!/bin/bash
# usage: valsh.sh NAME POLICY -> behind the shield, validation mazes and mixed with 3 unseen
cd /work/main
n=$1; p=$2; o=/work/runs/g7/ev
for k in maze mixed; do
  /work/bin/pd3 eval --checkpoint $p --suite /tmp/suites/val-$k --scenarios 2 --seed 11 --unseen 3 --config configs/eval-clutter-replan.toml --methods prm-ddpg-shield --no-figures --out $o/$n-$k-sh > $o/$n-$k-sh.log 2>&1
done
echo done > $o/$n.sh.done
