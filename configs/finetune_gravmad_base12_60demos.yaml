# The fourth and last run of the default model (2026-12-22, see models/README.md): the third run's weights
# (models/gravmad_base12 of 7891eb9) trained on for 3000 more steps on 60 demos a task (58 in training, 2 held out)
# instead of 20: the paper's data-scaling lever on a CPU budget. Record the data first
# (the first 20 episodes of each folder are the 20-demo recording's, same seeds):
#   for t in open_drawer slide_block_to_color_target push_buttons meat_off_grill close_jar light_bulb_in \
#            put_item_in_drawer stack_blocks insert_onto_square_peg stack_cups place_cups place_wine_at_rack_location; do
#     .venv/bin/gravmad-sim collect --task $t --episodes 60 --out data/60/$t --workers 2; done
data: [data/60/open_drawer, data/60/slide_block_to_color_target, data/60/push_buttons, data/60/meat_off_grill,
       data/60/close_jar, data/60/light_bulb_in, data/60/put_item_in_drawer, data/60/stack_blocks,
       data/60/insert_onto_square_peg, data/60/stack_cups, data/60/place_cups, data/60/place_wine_at_rack_location]
out: runs/gravmad_base12_60demos
init_from: models/gravmad_base12
policy_preset: gravmad
policy: {fps_tokens: 32, position_frame: target, fast_sampling_steps: 3}  # must match the weights' configuration;
# 3 DDIM steps hold the held-out precision (benchmarks/results/sampling_steps.md)
gravmap: {offset_range: 0}
num_points: 1024
batch_size: 8
steps: 3000
lr: 1.0e-4
val_episodes: 2
val_every: 500
checkpoint_every: 250
seed: 3
