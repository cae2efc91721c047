# GravMAD on the four base tasks, 20 demos each (as the paper). Record the data first:
#   for t in open_drawer slide_block_to_color_target push_buttons meat_off_grill; do
#     .venv/bin/gravmad-sim collect --task $t --episodes 20 --out data/$t --workers 2; done
data: [data/open_drawer, data/slide_block_to_color_target, data/push_buttons, data/meat_off_grill]
out: runs/gravmad_base4
policy_preset: gravmad
policy: {fps_tokens: 32, position_frame: gravmap}  # the keypose as its offset from the GravMap's anchor
gravmap: {offset_range: 1}  # training offsets U{-1..1} voxels (the paper: 3); README, Departures
num_points: 1024
batch_size: 8
steps: 3000
lr: 3.0e-4
val_episodes: 2
val_every: 500
checkpoint_every: 500
seed: 0
