# The 3D Diffuser Actor baseline on the paper's 12 base tasks, at the budget of the default GravMAD model's first three
# runs (10000 steps at batch 8; 1024 points, 32 scene tokens, 18 demos a task); configs/finetune_3dda_base12_60demos.yaml
# then adds its fourth (3000 steps on 60 demos a task).
# Until 2026-12-20 it ran 4000 steps (runs/3dda_base12, benchmarks/results/baseline_3dda_base12/); the 10000-step run is not yet made. Record the data first:
#   for t in open_drawer slide_block_to_color_target push_buttons meat_off_grill close_jar light_bulb_in \
#            put_item_in_drawer stack_blocks insert_onto_square_peg stack_cups place_cups place_wine_at_rack_location; do
#     .venv/bin/gravmad-sim collect --task $t --episodes 20 --out data/$t --workers 2; done
data: [data/open_drawer, data/slide_block_to_color_target, data/push_buttons, data/meat_off_grill,
       data/close_jar, data/light_bulb_in, data/put_item_in_drawer, data/stack_blocks,
       data/insert_onto_square_peg, data/stack_cups, data/place_cups, data/place_wine_at_rack_location]
out: runs/3dda_base12_10k
policy_preset: 3d_diffuser_actor
policy: {fps_tokens: 32}
num_points: 1024
batch_size: 8
steps: 10000
lr: 3.0e-4
val_episodes: 2
val_every: 2500
checkpoint_every: 1000
seed: 0
