# The base-4 recipe (train_gravmad_base4.yaml) with the keypose relative to the GravMap's exact target (position_frame 'target'), offsets 0: the A/B.
data: [data/open_drawer, data/slide_block_to_color_target, data/push_buttons, data/meat_off_grill]
out: runs/gravmad_base4_target_o0
policy_preset: gravmad
policy: {fps_tokens: 32, position_frame: target}  # the keypose as its offset from the GravMap's exact target
gravmap: {offset_range: 0}
num_points: 1024
batch_size: 8
steps: 3000
lr: 3.0e-4
val_episodes: 2
val_every: 500
checkpoint_every: 500
seed: 0
