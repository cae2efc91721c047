# The Act3D baseline at the default GravMAD model's budget and data: its 10000-step run on 18 demos a task
# (configs/train_act3d_base12.yaml, runs/act3d_base12_10k) trained on for 3000 more steps on 60 demos a task (58 in
# training, 2 held out), as configs/finetune_gravmad_base12_60demos.yaml trains GravMAD. Record data/60 first (see there).
data: [data/60/open_drawer, data/60/slide_block_to_color_target, data/60/push_buttons, data/60/meat_off_grill,
       data/60/close_jar, data/60/light_bulb_in, data/60/put_item_in_drawer, data/60/stack_blocks,
       data/60/insert_onto_square_peg, data/60/stack_cups, data/60/place_cups, data/60/place_wine_at_rack_location]
out: runs/act3d_base12_60demos
init_from: runs/act3d_base12_10k/checkpoint
policy_preset: act3d
num_points: 1024
batch_size: 8
steps: 3000
lr: 1.0e-4
val_episodes: 2
val_every: 500
checkpoint_every: 250
seed: 3
