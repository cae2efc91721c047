# GravMAD on the paper's 12 base tasks, 20 demos each, one multi-task model, the keypose relative to the
# GravMap's exact target, no training offsets, and each sample conditioned on the sub-goal the policy is given
# at run time: the offline planner's, over the demo's starting ground truth, tracked along its keyposes
# (subgoals: plan; the paper's are the demo's own sub-goal keyposes). Record the data first:
#   for t in open_drawer slide_block_to_color_target push_buttons meat_off_grill close_jar light_bulb_in \
#            put_item_in_drawer stack_blocks insert_onto_square_peg stack_cups place_cups place_wine_at_rack_location; do
#     .venv/bin/gravmad-sim collect --task $t --episodes 20 --out data/$t --workers 2; done
data: [data/open_drawer, data/slide_block_to_color_target, data/push_buttons, data/meat_off_grill,
       data/close_jar, data/light_bulb_in, data/put_item_in_drawer, data/stack_blocks,
       data/insert_onto_square_peg, data/stack_cups, data/place_cups, data/place_wine_at_rack_location]
out: runs/gravmad_base12_plan
policy_preset: gravmad
policy: {fps_tokens: 32, position_frame: target}  # the keypose as its offset from the GravMap's exact target
gravmap: {offset_range: 0}  # no training offsets: benchmarks/results/target_frame (README)
subgoals: plan
num_points: 1024
batch_size: 8
steps: 6000
lr: 3.0e-4
val_episodes: 2
val_every: 1000
checkpoint_every: 1000
seed: 0
