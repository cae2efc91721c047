# The Act3D baseline (modeling_act3d.py: ghost points coarse to fine, no diffusion, no sub-goal) on the paper's 12
# base tasks at the budget of the default GravMAD model's first three runs (10000 steps at batch 8; 1024 points,
# 18 demos a task), as configs/train_3dda_base12.yaml trains 3D Diffuser Actor; then
# configs/finetune_act3d_base12_60demos.yaml adds the fourth (3000 steps on 60 demos a task). Record the data first
# (see configs/train_3dda_base12.yaml).
data: [data/open_drawer, data/slide_block_to_color_target, data/push_buttons, data/meat_off_grill,
       data/close_jar, data/light_bulb_in, data/put_item_in_drawer, data/stack_blocks,
       data/insert_onto_square_peg, data/stack_cups, data/place_cups, data/place_wine_at_rack_location]
out: runs/act3d_base12_10k
policy_preset: act3d
num_points: 1024
batch_size: 8
steps: 10000
lr: 3.0e-4
val_episodes: 2
val_every: 2500
checkpoint_every: 1000
seed: 0
