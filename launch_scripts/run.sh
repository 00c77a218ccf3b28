#!/usr/bin/env bash
# The main job on the default task (sets up first if needed):
#   1. Recognize: plan + staged dense reward program for the task, gated on expert demos
#   2. Sense: KMV-MAE pretraining (cpu preset) on the task's four-view expert demos, with reconstructions
#   3. Plan + Act: `robohorizon train` -- by default the one-process loop, 1,000 demo-only updates of the RSSM world
#      model + actor-critic + BC on the frozen KMV-MAE features with the settings measured best on this 2-core
#      machine (AGENT_SETS below; docs/train.md "the actor's learning-rate schedule": 42% / 36% of 50 held-out
#      seeds on phone_on_base, two training seeds); IN_PROCESS=0 runs the supervised actor/learner graph instead
#      (replay_node, learner_node, ACTORS x sim_node + reward_node + actor_node, recorder) for TRAIN_STEPS env steps
# Everything lands in runs/<task>/ (demos as an episode store + MCAP, reward program + gate report + plot,
# KMV-MAE checkpoints, TensorBoard scalars, reconstruction PNGs, the training run in runs/<task>/train).
#   bash launch_scripts/run.sh                       # default: phone_on_base
#   TASK=put_item_in_drawer DEMOS=20 STEPS=1500 IN_PROCESS=0 TRAIN_STEPS=5000 ACTORS=2 bash launch_scripts/run.sh
#   RESOLUTION=96 bash launch_scripts/run.sh         # demos and KMV-MAE at 96 px (MV-MWM's size; the preset's is 64)
#   4. evaluation on EVAL_EPISODES (50) held-out seeds -> runs/<task>/results (JSON, TABLE.md, curves.png, videos)
# Ctrl-C during training stops the graph and leaves a run that the same command resumes.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
TASK="${TASK:-phone_on_base}"
DEMOS="${DEMOS:-50}"
STEPS="${STEPS:-750}"
IN_PROCESS="${IN_PROCESS:-1}"
# The one-process default trains on the demos alone (env steps added after them measured no gain so far,
# docs/train.md); the graph's run ends at TRAIN_STEPS env steps, so it gets some.
if [ "$IN_PROCESS" = "1" ]; then TRAIN_STEPS="${TRAIN_STEPS:-0}"; else TRAIN_STEPS="${TRAIN_STEPS:-20000}"; fi
PRETRAIN_UPDATES="${PRETRAIN_UPDATES:-1000}"
ACTORS="${ACTORS:-1}"
# What the agent's defaults (MV-MWM's) change to for this budget, each measured one at a time in docs/train.md: the
# BC term as the BC baseline's (untruncated density, weight 1000 against the imagination term), the actor on the
# standardised tokens and the previous xyz instead of the RSSM state, its learning rate annealed by the BC
# baseline's one-cycle over the demo-only updates. AGENT_SETS="" gives the defaults back.
AGENT_SETS="${AGENT_SETS-agent.bc_truncated_nll=false agent.feat_standardize=true agent.actor_obs=true agent.bc_scale=1000 agent.actor_state=false agent.actor_cycle_updates=$PRETRAIN_UPDATES}"
PRESET="${PRESET:-cpu}"
# Camera size of the demos, the KMV-MAE and so of the env the policy acts in (training and evaluation follow the
# encoder's). Empty: the preset's (cpu 64 px).
RESOLUTION="${RESOLUTION:-}"
DEMO_ARGS=(); SENSE_ARGS=()
if [ -n "$RESOLUTION" ]; then DEMO_ARGS=(--resolution "$RESOLUTION"); SENSE_ARGS=(--set "resolution=$RESOLUTION"); fi
OUT="${OUT:-$ROOT/runs/$TASK}"
bash "$ROOT/launch_scripts/setup.sh"
# shellcheck disable=SC1091
source "$ROOT/launch_scripts/env.sh"
export MPLBACKEND=Agg
cd "$ROOT"
echo "== doctor"
robohorizon doctor
echo "== demos: $DEMOS expert demos of $TASK -> $OUT/demos"
if [ -f "$OUT/demos/meta/info.json" ] && [ "$(python -c "import json,sys; print(json.load(open(sys.argv[1]))['num_episodes'])" "$OUT/demos/meta/info.json")" -ge "$DEMOS" ]; then
  have="$(python -c "import json,sys; print(json.load(open(sys.argv[1])).get('resolution', ''))" "$OUT/demos/meta/info.json")"
  if [ -n "$RESOLUTION" ] && [ "$have" != "$RESOLUTION" ]; then
    echo "run.sh: $OUT/demos holds ${have} px demos but RESOLUTION=$RESOLUTION; use another OUT or delete $OUT (its encoder and training are at ${have} px too)" >&2
    exit 2
  fi
  echo "   (already there; delete $OUT/demos to regenerate)"
else
  rm -rf "$OUT/demos"
  robohorizon demos --task "$TASK" --num "$DEMOS" --out "$OUT/demos" "${DEMO_ARGS[@]}"
fi
echo "== recognize: reward program for $TASK (offline plan compiler; --backend openai for an LLM)"
robohorizon reward --task "$TASK" --demos "$OUT/demos" --check --out "$OUT/reward_check.png" --save-dir "$OUT/reward"
# KMV-MAE pretraining and the one-process loop each run alone (the loop's updates, simulator and policy one after
# another), so torch gets every core (0) for both unless TRAIN_THREADS says otherwise. Measured on the 2-core machine
# idle (benchmarks/update_breakdown.py, this arm): 1.26 s an update on 2 threads, 1.98 s on one; next to other jobs
# one thread is faster (docs/plan.md; TRAIN_THREADS=1). The graph's learner keeps train.threads (1: its actors and
# sims share the cores).
TRAIN_THREADS="${TRAIN_THREADS:-0}"
echo "== sense: KMV-MAE pretraining ($PRESET preset, $STEPS steps) -> $OUT/kmv_mae"
robohorizon pretrain --task "$TASK" --demos "$OUT/demos" --preset "$PRESET" --out "$OUT/kmv_mae" --steps "$STEPS" --resume \
    --threads "$TRAIN_THREADS" "${SENSE_ARGS[@]}"
TRAIN_ARGS=(--task "$TASK" --preset "$PRESET" --mae "$OUT/kmv_mae" --demos "$OUT/demos" --out "$OUT/train"
            --steps "$TRAIN_STEPS" --set "pretrain_updates=$PRETRAIN_UPDATES" --resume)   # --resume: continue a
            # stopped run, or start fresh when there is none
for kv in $AGENT_SETS; do TRAIN_ARGS+=(--agent-set "$kv"); done
# The one-process trainer's own final evaluation would run the same 50 held-out seeds as step 4's `robohorizon eval`
# (identical numbers on the three short tasks); step 4 alone evaluates, which saves those minutes (162 s of the 37
# minutes on phone_on_base, README).
if [ "$IN_PROCESS" = "1" ]; then TRAIN_ARGS+=(--in-process --set "threads=$TRAIN_THREADS" --set final_eval_episodes=0)
else TRAIN_ARGS+=(--actors "$ACTORS"); fi
echo "== plan + act: robohorizon train ${TRAIN_ARGS[*]}"
robohorizon train "${TRAIN_ARGS[@]}"
EVAL_EPISODES="${EVAL_EPISODES:-50}"
echo "== evaluate: $EVAL_EPISODES held-out seeds, front camera, no exploration -> $OUT/results"
mkdir -p "$OUT/results"
robohorizon eval --run "$OUT/train" --episodes "$EVAL_EPISODES" --agent robohorizon --results "$OUT/results" \
    --out "$OUT/results/eval.json" --video 2 --video-dir "$OUT/results/videos" --quiet
robohorizon table --results "$OUT/results"
robohorizon curves "$OUT/train" --out "$OUT/results/curves.png" --title "$TASK: training episodes"
SUCCESS="$(python -c "import json,sys; print('%.0f%%' % (100 * json.load(open(sys.argv[1]))['runs'][0]['success_rate']))" "$OUT/results/eval.json")"
echo "== done: $TASK success rate $SUCCESS over $EVAL_EPISODES held-out seeds"
echo "   table:   $OUT/results/TABLE.md      (the repository's: benchmarks/results/TABLE.md)"
echo "   plots:   $OUT/results/curves.png, $OUT/reward_check.png, $OUT/kmv_mae/"
echo "   videos:  $OUT/results/videos/"
if [ "$IN_PROCESS" = "1" ]; then
  echo "   MCAP:    $OUT/demos (the demos' recording); the one-process loop records no MCAP"
else
  echo "   MCAP:    $OUT/train/recording/graph.mcap (observations, actions, rewards of every pair)"
fi
