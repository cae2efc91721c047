# The 3D Diffuser Actor baseline on the paper's 12 base tasks, at the budget of a GravMAD 12-task checkpoint
# (4000 steps at batch 8, 1024 points, 32 scene tokens, 18 demos a task; GravMAD's success at 4000 steps of the
# 8000-step run is in benchmarks/results/policy_base12_target/success_vs_steps.md). Record the data first:
#   for t in open_drawer slide_block_to_color_target push_buttons meat_off_grill close_jar light_bulb_in \
#            put_item_in_drawer stack_blocks insert_onto_square_peg stack_cups place_cups place_wine_at_rack_location; do
#     .venv/bin/gravmad-sim collect --task $t --episodes 20 --out data/$t --workers 2; done
data: [data/open_drawer, data/slide_block_to_color_target, data/push_buttons, data/meat_off_grill,
       data/close_jar, data/light_bulb_in, data/put_item_in_drawer, data/stack_blocks,
       data/insert_onto_square_peg, data/stack_cups, data/place_cups, data/place_wine_at_rack_location]
out: runs/3dda_base12
policy_preset: 3d_diffuser_actor
policy: {fps_tokens: 32}
num_points: 1024
batch_size: 8
steps: 4000
lr: 3.0e-4
val_episodes: 2
val_every: 1000
checkpoint_every: 1000
seed: 0
