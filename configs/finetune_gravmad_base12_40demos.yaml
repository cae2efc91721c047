# The demos curve's middle point (2026-12-22): the default model's third-run weights (models/gravmad_base12 of
# 7891eb9, 18 demos a task) trained on for 3000 more steps on 40 demos a task (38 in training, 2 held out), the
# same run as configs/finetune_gravmad_base12_60demos.yaml on fewer demos. Restore those weights and record first:
#   mkdir -p runs/gravmad_base12_7891eb9
#   for f in config.json model.safetensors; do git show 7891eb9:models/gravmad_base12/$f > runs/gravmad_base12_7891eb9/$f; done
#   for t in open_drawer slide_block_to_color_target push_buttons meat_off_grill close_jar light_bulb_in \
#            put_item_in_drawer stack_blocks insert_onto_square_peg stack_cups place_cups place_wine_at_rack_location; do
#     .venv/bin/gravmad-sim collect --task $t --episodes 40 --out data/40/$t --workers 2; done
data: [data/40/open_drawer, data/40/slide_block_to_color_target, data/40/push_buttons, data/40/meat_off_grill,
       data/40/close_jar, data/40/light_bulb_in, data/40/put_item_in_drawer, data/40/stack_blocks,
       data/40/insert_onto_square_peg, data/40/stack_cups, data/40/place_cups, data/40/place_wine_at_rack_location]
out: runs/gravmad_base12_40demos
init_from: runs/gravmad_base12_7891eb9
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
