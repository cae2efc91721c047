# The base-4 recipe (train_gravmad_base4.yaml) with the training augmentation (data/augmentation.py): the A/B.
data: [data/open_drawer, data/slide_block_to_color_target, data/push_buttons, data/meat_off_grill]
out: runs/gravmad_base4_aug
policy_preset: gravmad
policy: {fps_tokens: 32, position_frame: gravmap}  # the keypose as its offset from the GravMap's anchor
gravmap: {offset_range: 1}  # training offsets U{-1..1} voxels (the paper: 3); README, Departures
augment: {shift_m: 0.04, z_shift_m: 0.02, yaw_deg: 10, proprio_noise_m: 0.01}
num_points: 1024
batch_size: 8
steps: 3000
lr: 3.0e-4
val_episodes: 2
val_every: 500
checkpoint_every: 500
seed: 0
