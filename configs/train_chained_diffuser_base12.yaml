# ChainedDiffuser's trajectory diffuser (modeling_chained_diffuser.py) on the paper's 12 base tasks: the demos'
# joint paths between consecutive keyposes (data/segments.py), 58 demos a task (2 held out), 256 scene points.
# Evaluated as ChainedDiffuser (Oracle): `gravmad-sim eval --checkpoint runs/chained_diffuser_base12/checkpoint`
# gives it the expert's keyposes of each episode. Record data/60 first (see configs/finetune_gravmad_base12_60demos.yaml).
data: [data/60/open_drawer, data/60/slide_block_to_color_target, data/60/push_buttons, data/60/meat_off_grill,
       data/60/close_jar, data/60/light_bulb_in, data/60/put_item_in_drawer, data/60/stack_blocks,
       data/60/insert_onto_square_peg, data/60/stack_cups, data/60/place_cups, data/60/place_wine_at_rack_location]
out: runs/chained_diffuser_base12
policy_preset: chained_diffuser
num_points: 256
batch_size: 64
steps: 4000
lr: 3.0e-4
val_episodes: 2
val_every: 1000
checkpoint_every: 500
seed: 0
