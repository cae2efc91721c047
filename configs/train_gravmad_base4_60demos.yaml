# The base-4 recipe (train_gravmad_base4.yaml) on 60 demos per task: the data-scaling point.
# Record the 40 extra demos per task first (seeds 20-59):
#   for t in open_drawer slide_block_to_color_target push_buttons meat_off_grill; do
#     .venv/bin/gravmad-sim collect --task $t --episodes 40 --seed-start 20 --out data/more/$t --workers 2; done
data: [data/open_drawer, data/slide_block_to_color_target, data/push_buttons, data/meat_off_grill,
       data/more/open_drawer, data/more/slide_block_to_color_target, data/more/push_buttons, data/more/meat_off_grill]
out: runs/gravmad_base4_60demos
policy_preset: gravmad
policy: {fps_tokens: 32, position_frame: gravmap}
gravmap: {offset_range: 1}
num_points: 1024
batch_size: 8
steps: 3000
lr: 3.0e-4
val_episodes: 2
val_every: 500
checkpoint_every: 500
seed: 0
