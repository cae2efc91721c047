# The fourth stage of the default 12-task model (models/README.md): models/gravmad_base12 as of 7891eb9 (the third
# stage, configs/finetune_gravmad_base12_push.yaml) trained on for 1000 more steps, the same recipe and demos, seed 3.
data: [data/open_drawer, data/slide_block_to_color_target, data/push_buttons, data/meat_off_grill,
       data/close_jar, data/light_bulb_in, data/put_item_in_drawer, data/stack_blocks,
       data/insert_onto_square_peg, data/stack_cups, data/place_cups, data/place_wine_at_rack_location]
out: runs/gravmad_base12_push2
init_from: models/gravmad_base12
policy_preset: gravmad
policy: {fps_tokens: 32, position_frame: target}  # must match the weights' configuration
gravmap: {offset_range: 0}
num_points: 1024
batch_size: 8
steps: 1000
lr: 1.0e-4
val_episodes: 2
val_every: 500
checkpoint_every: 250
seed: 3
