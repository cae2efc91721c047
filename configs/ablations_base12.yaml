# The paper's ablations (Table 3) on one shared, small budget: each preset trained from scratch for
# 1000 steps at batch 8 on the 20-demo base set, otherwise the shipped model's recipe (target frame,
# no training offsets, DDIM 3). One run per preset:
#   for p in gravmad wo_gravmap wo_contrastive wo_cost_map wo_gripper_map wo_aux_losses guided_rotation pointnet; do
#     .venv/bin/gravmad train --config configs/ablations_base12.yaml --preset $p --out runs/ablations/$p --resume; done
# Record the data first (configs/train_gravmad_base12_target.yaml gives the command).
data: [data/open_drawer, data/slide_block_to_color_target, data/push_buttons, data/meat_off_grill,
       data/close_jar, data/light_bulb_in, data/put_item_in_drawer, data/stack_blocks,
       data/insert_onto_square_peg, data/stack_cups, data/place_cups, data/place_wine_at_rack_location]
out: runs/ablations/gravmad
policy_preset: gravmad
policy: {fps_tokens: 32, position_frame: target, fast_sampling_steps: 3}
gravmap: {offset_range: 0}
num_points: 1024
batch_size: 8
steps: 1000
lr: 3.0e-4
val_episodes: 2
val_every: 500
checkpoint_every: 250
seed: 0
