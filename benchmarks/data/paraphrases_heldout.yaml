# A third hand-written paraphrase set (issue 16), written after the parser changes and
# committed before it was ever run: a held-out measure, not used to tune the parser.
# Same format and runner:
#   .venv/bin/python benchmarks/paraphrases.py --data benchmarks/data/paraphrases_heldout.yaml \
#       --out benchmarks/results/paraphrases_heldout
tasks:
  open_drawer:
    variation: 1
    instructions:
      - robot, could you get the middle drawer of the cabinet open
      - please draw out the middle drawer
      - pull on the handle of the middle drawer until it is open
      - open the drawer that sits in the middle
      - would you mind pulling out the centre drawer
  open_drawer_small:
    variation: 1
    instructions:
      - open the little cabinet's centre drawer
      - pull the middle drawer of the small cabinet out
      - get the middle drawer open please
      - yank open the middle drawer
      - could you draw the middle drawer out of the cabinet
  close_drawer:
    variation: 1
    instructions:
      - close the open drawer
      - shove the middle drawer closed
      - please push in the middle drawer
      - shut the middle one of the three drawers
      - the middle drawer should be closed
  put_item_in_drawer:
    variation: 1
    instructions:
      - put the cube away in the middle drawer
      - place the block into the drawer in the centre
      - could you store the item in the middle drawer of the cabinet
      - open the middle drawer, then drop the block inside it
      - stash the block in the middle drawer
  push_buttons:
    variation: 45
    instructions:
      - press the navy button, after that the cyan button and then the blue button
      - go press the navy one, then cyan, then blue
      - push navy first, then cyan, and blue last
      - press the navy, the cyan and the blue button, in that order
      - hit the navy button; hit the cyan button; hit the blue button
  push_button_light:
    variation: 1
    instructions:
      - press the one button whose colour is the same as the light
      - push whichever button has the light's colour
      - press the button that is coloured the same as the light
      - push down on the button matching the light
      - press the button that has the same colour as the lamp
  push_buttons_shape:
    variation: 1
    instructions:
      - press the buttons in order from the smallest to the largest
      - push the smallest button, then the medium-sized button, then the largest button
      - press the buttons one after another by size, starting with the littlest
      - push the buttons going from small to large
      - press the little one, then the medium one, then the big one
  meat_off_grill:
    variation: 1
    instructions:
      - get the steak off the grill and set it down beside it
      - take the beef off the grill, please
      - lift the steak from the grill and put it on the side
      - remove the steak off of the barbecue
      - pick up the steak from the grill and place it to the side
  meat_on_grill:
    variation: 1
    instructions:
      - please lay the steak onto the grill
      - put the beef on top of the grill
      - move the steak over to the grill
      - pick the steak up and set it down on the barbecue
      - could you place the steak onto the griddle
  slide_block_to_color_target:
    variation: 1
    instructions:
      - push the cube over to the blue target
      - slide the block until it sits on the blue square
      - nudge the block onto the blue patch
      - slide the block in the direction of the blue target
      - move the block to the blue target by pushing it
  close_jar:
    variation: 1
    instructions:
      - screw the cap on the maroon jar
      - close up the maroon jar with its lid
      - take the lid and put it on the maroon jar
      - please seal the jar that is maroon
      - lift the lid off the table and screw it onto the maroon jar
  close_jar_distractor:
    variation: 1
    instructions:
      - put the lid onto the maroon jar please
      - close the jar that is maroon
      - cap the maroon jar with the lid
      - pick up the lid and close the maroon jar with it
      - seal up the maroon jar
  close_jar_banana:
    variation: 1
    instructions:
      - close the jar closest to the banana with the lid
      - put the lid on the jar that is next to the banana
      - screw the lid onto whichever jar is nearest the banana
      - seal the jar beside the banana
      - cap the jar near the banana
  button_close_jar:
    variation: 1
    instructions:
      - close the maroon jar, then push the button
      - put the lid on the maroon jar and after that press the button
      - cap the maroon jar and then press the button
      - first seal the maroon jar, then hit the button
      - close the maroon jar and then push down the button
  light_bulb_in:
    variation: 1
    instructions:
      - take the maroon bulb out of its holder and put it into the lamp
      - screw the maroon lightbulb into the lamp
      - place the maroon bulb into the lamp and screw it in
      - lift the maroon bulb and screw it into the lamp
      - install the maroon light bulb
  insert_onto_square_peg:
    variation: 1
    instructions:
      - slide the ring down onto the maroon spoke
      - put the ring around the maroon spoke
      - place the ring over the maroon peg
      - pick up the ring and slide it onto the maroon spoke
      - could you put the ring onto the maroon post
  place_wine_at_rack_location:
    variation: 1
    instructions:
      - place the wine bottle into the middle slot of the rack
      - put the bottle of wine into the centre of the rack
      - slide the wine bottle into the rack's middle slot
      - set the bottle down in the middle of the wine rack
      - put the wine in the middle position of the rack
  pour_from_cup_to_cup:
    variation: 1
    instructions:
      - pour the liquid of the maroon cup into the gray cup
      - tip the contents of the maroon cup into the gray cup
      - empty the maroon cup out into the grey cup
      - pick up the maroon cup and empty it into the gray cup
      - pour the maroon cup's water into the gray cup
  stack_blocks:
    variation: 1
    instructions:
      - stack 2 of the maroon cubes
      - set one maroon block on top of another maroon block
      - make a tower of two maroon blocks
      - please pile 2 maroon blocks on top of each other
      - build a stack of two maroon cubes
  condition_block:
    variation: 1
    instructions:
      - stack two maroon blocks and then put the black block on top if it exists
      - build a tower from two maroon cubes and add the black cube if there is one
      - stack 2 maroon blocks, and if there is a black block, add it on top
      - make a tower of two maroon blocks, then put a black block on top if one exists
      - stack a pair of maroon cubes and add a black cube if it exists
  stack_cups:
    variation: 1
    instructions:
      - stack the two other cups into the maroon cup
      - put the remaining cups inside the maroon cup
      - nest the other cups inside the maroon one
      - stack the rest of the cups on top of the maroon cup
      - place the other two cups in the maroon cup
  stack_cups_blocks:
    variation: 1
    instructions:
      - stack the other cups on the cup that matches the colour most of the blocks have
      - figure out which colour most blocks are and stack the other cups on the cup of that colour
      - put the other cups in the cup whose colour is the most common among the blocks
      - stack the remaining cups on top of the cup with the most common colour of the blocks
      - identify the most common colour among the blocks, then stack the other cups on the cup of that colour
  place_cups:
    variation: 1
    instructions:
      - place two of the cups onto the cup holder
      - put 2 cups in the holder
      - set two cups down on the cup holder
      - could you put a couple of cups on the cup holder
      - pick up two of the cups and put them on the holder
refuse:
  open_drawer:
    - {text: open the fourth drawer from the top, why: only three drawers}
    - {text: open the middle drawer and shut it at the same time, why: contradictory}
    - {text: open the middle drawer with a crowbar, why: out of vocabulary}
  close_drawer:
    - {text: close the drawer that is not there, why: negation of existence}
  put_item_in_drawer:
    - {text: put the cabinet in the middle drawer, why: impossible}
  push_buttons:
    - {text: press the navy button or the cyan button, why: open choice}
    - {text: push the orange button, then the cyan button, why: no orange button}
    - {text: ignore the navy button, why: nothing to do}
  push_button_light:
    - {text: press the button with the same colour as the banana, why: no banana}
  push_buttons_shape:
    - {text: press the fourth smallest button, why: only three buttons}
    - {text: press the buttons from the largest to the smallest and from the smallest to the largest, why: contradictory}
  meat_off_grill:
    - {text: take the chicken and the steak off the grill at the same time, why: simultaneous}
    - {text: take the pork off the grill, why: no pork}
  meat_on_grill:
    - {text: put the steak on the grill and never take it off, why: negation}
  slide_block_to_color_target:
    - {text: slide the block to the orange target, why: no orange target}
    - {text: lift the blue target onto the block, why: fixed object}
  close_jar:
    - {text: put the maroon jar on the lid, why: impossible order}
    - {text: open the maroon jar, why: no skill to unscrew}
  close_jar_banana:
    - {text: put the banana in the jar, why: out of scope}
  button_close_jar:
    - {text: press the button without closing the jar, why: negation}
  light_bulb_in:
    - {text: smash the maroon bulb, why: unsafe}
  place_wine_at_rack_location:
    - {text: pour the wine into the rack, why: impossible}
  pour_from_cup_to_cup:
    - {text: pour the gray cup into the purple cup, why: no purple cup}
  stack_blocks:
    - {text: stack the maroon blocks on the white block and on the gray block, why: two destinations}
  stack_cups:
    - {text: stack the cups on the maroon cup and on the gray cup, why: two destinations}
  place_cups:
    - {text: place four cups on the cup holder, why: only three cups}
