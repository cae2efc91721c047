# The third stage of the default 12-task model (models/README.md): models/gravmad_base12 as of 6399f8a trained on
# for 1000 more steps on the same 240 demos with the push-start sub-goals (a touch task's keypose from which a push
# starts: the spot behind the slide_block block). Record the data first (configs/train_gravmad_base12_target.yaml).
data: [data/open_drawer, data/slide_block_to_color_target, data/push_buttons, data/meat_off_grill,
       data/close_jar, data/light_bulb_in, data/put_item_in_drawer, data/stack_blocks,
       data/insert_onto_square_peg, data/stack_cups, data/place_cups, data/place_wine_at_rack_location]
out: runs/gravmad_base12_push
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
seed: 2
