# A second, fresh hand-written paraphrase set (issue 16, parts 1-2), written before the parser
# changes that followed the first set (benchmarks/data/paraphrases.yaml) and kept apart from
# it: the parser is improved on the first set's misses, and this set shows whether those
# changes carry over to sentences it was not tuned on. Same format and runner:
#   .venv/bin/python benchmarks/paraphrases.py --data benchmarks/data/paraphrases_fresh.yaml \
#       --out benchmarks/results/paraphrases_fresh
tasks:
  open_drawer:
    variation: 1
    instructions:
      - would you be so kind as to open the middle drawer
      - pull the middle one of the drawers open
      - open the drawer between the top and the bottom ones
      - yank the middle drawer open
      - robot, please pull out the middle drawer of the cabinet
      - i want the middle drawer open
      - grab the middle drawer's handle and open it
      - open the middle cabinet drawer, please
      - slowly slide the middle drawer out
      - could you quickly open the center drawer?
  open_drawer_small:
    variation: 1
    instructions:
      - open the drawer in the middle of the small cabinet
      - please pull the centre drawer out
      - can you open up the middle drawer for me
      - grab the handle of the middle drawer and slide it out
      - open the middle drawer of the little cabinet please
      - pull open the drawer in the centre
      - go and open the middle drawer
      - the drawer in the middle needs to be opened
      - open the middle one
      - slide open the middle drawer, thanks
  close_drawer:
    variation: 1
    instructions:
      - please close the middle drawer
      - push the middle drawer closed
      - shut the drawer in the middle of the cabinet
      - could you push the middle drawer shut
      - close the centre drawer
      - push the middle drawer back in
      - slam the middle drawer shut
      - would you close the drawer in the middle for me
      - i need you to shut the middle drawer
      - go ahead and close the middle drawer, thanks
  put_item_in_drawer:
    variation: 1
    instructions:
      - put the block into the middle drawer
      - please place the item inside the middle drawer
      - store the block in the middle drawer
      - could you put the cube in the middle drawer
      - open the middle drawer and put the block in it
      - open the middle drawer, then put the item inside
      - drop the block into the drawer in the middle
      - stow the item away in the centre drawer
      - pick up the block and place it in the middle drawer
      - tuck the block into the middle drawer
  push_buttons:
    variation: 45
    instructions:
      - press navy, then cyan, then blue
      - push the navy button first, then the cyan one, and finally the blue one
      - press the navy button, the cyan button and then the blue button
      - first hit the navy button, next the cyan button, last the blue button
      - please push the buttons in this order, navy, cyan, blue
      - tap the navy button, after that the cyan button, after that the blue button
      - push the navy one, then the cyan one, then the blue one
      - could you press the navy, cyan and blue buttons in that order
      - press the navy button and then the cyan button and then the blue button
      - start with the navy button, then press the cyan button, then the blue button
  push_button_light:
    variation: 1
    instructions:
      - press the button that matches the colour of the light
      - push the button the same colour as the lamp light
      - find the button whose colour is the light's colour and press it
      - please press the button coloured like the light
      - hit the button which has the same colour as the light
      - push the button that is the colour of the light
      - press whichever button matches the light
      - push the button matching the light's colour
      - tap the button that shares its colour with the light
      - could you push the button that has the same color as the light
  push_buttons_shape:
    variation: 1
    instructions:
      - press the buttons from the smallest to the biggest
      - push the buttons in increasing size
      - press the small button, then the medium button, then the large button
      - push each button in order of size, smallest first
      - press the tiniest button first, then the middle one, then the biggest one
      - starting with the smallest, press the buttons in order of size
      - please press the buttons by size from small to big
      - press the buttons in ascending order of size
      - push the little button, then the medium one, then the big one
      - could you push the buttons from smallest to largest
  meat_off_grill:
    variation: 1
    instructions:
      - take the steak off of the grill
      - please remove the steak from the grill
      - lift the steak off the grill and put it next to it
      - get the steak off the grill
      - take the beef off the grill
      - pick the steak up off the grill and put it on the table beside it
      - could you take the steak off the barbecue
      - move the steak from the grill to the side
      - grab the steak and take it off the grill
      - remove the piece of steak from the grill
  meat_on_grill:
    variation: 1
    instructions:
      - put the steak onto the grill
      - please place the steak on top of the grill
      - lay the steak on the grill
      - could you put the steak on the barbecue
      - grab the steak and set it on the grill
      - move the steak onto the grill
      - put the piece of steak on the grill
      - pick the steak up and place it onto the grill
      - set the beef down on the grill
      - i'd like the steak put on the grill
  slide_block_to_color_target:
    variation: 1
    instructions:
      - push the block onto the blue target
      - slide the cube to the blue square
      - please slide the block over to the blue target
      - shove the block onto the blue target
      - move the block onto the blue target by sliding it
      - nudge the block until it sits on the blue target
      - push the cube towards the blue target
      - slide the block so that it is on the blue square
      - could you slide the block to the blue one
      - drag the block onto the blue target
  close_jar:
    variation: 1
    instructions:
      - put the lid on the maroon jar
      - screw the lid onto the maroon jar
      - please close the maroon jar with the lid
      - cap the maroon jar
      - pick up the lid and screw it onto the maroon jar
      - seal the maroon jar
      - place the lid on top of the maroon jar
      - could you close the maroon coloured jar
      - close the jar that is maroon
      - put the cap on the maroon jar
  close_jar_distractor:
    variation: 1
    instructions:
      - put the lid on the maroon jar
      - screw the lid onto the maroon jar please
      - close the maroon jar with its lid
      - cap the maroon jar
      - seal the maroon jar with the lid
      - place the lid onto the maroon jar
      - grab the lid and put it on the maroon jar
      - close the maroon jar, thanks
      - could you close up the maroon jar
      - screw the cap onto the jar that is maroon
  close_jar_banana:
    variation: 1
    instructions:
      - close the jar nearest the banana
      - put the lid on the jar closest to the banana
      - screw the lid onto the jar beside the banana
      - close the jar by the banana
      - please close the jar that is next to the banana
      - put the lid onto the jar nearer to the banana
      - seal the jar closest to the banana
      - cap the jar that is closer to the banana
      - could you close the jar which is nearest to the banana
      - screw the lid on the jar near the banana
  button_close_jar:
    variation: 1
    instructions:
      - close the maroon jar and then press the button
      - put the lid on the maroon jar, then push the button
      - screw the lid onto the maroon jar, after that press the button
      - first close the maroon jar, then push the button
      - seal the maroon jar and press the button afterwards
      - please close the maroon jar and then hit the button
      - cap the maroon jar, then press the button
      - close the maroon jar with the lid and then push the button
      - put the lid onto the maroon jar and then press the button
      - after closing the maroon jar, push the button
  light_bulb_in:
    variation: 1
    instructions:
      - put the maroon bulb into the lamp
      - screw the maroon bulb into the lamp
      - please screw in the maroon light bulb
      - take the maroon bulb and screw it into the lamp
      - pick up the maroon light bulb and put it in the lamp
      - install the maroon bulb in the lamp
      - could you screw the maroon bulb in
      - fit the maroon light bulb into the lamp
      - take the bulb from the maroon holder and screw it into the lamp
      - place the maroon light bulb in the lamp
  insert_onto_square_peg:
    variation: 1
    instructions:
      - put the ring onto the maroon spoke
      - place the ring on the maroon peg
      - slide the ring over the maroon spoke
      - could you put the ring on the maroon spoke
      - pick up the ring and put it on the maroon spoke
      - thread the ring onto the maroon spoke
      - drop the ring onto the maroon spoke
      - please place the ring onto the maroon peg
      - move the ring to the maroon spoke
      - put the ring on the spoke that is maroon
  place_wine_at_rack_location:
    variation: 1
    instructions:
      - put the wine bottle in the middle of the rack
      - place the bottle in the middle slot of the wine rack
      - please put the wine in the centre of the rack
      - set the bottle of wine in the middle slot
      - put the wine bottle into the rack's middle slot
      - could you place the wine bottle in the middle of the rack
      - move the wine bottle to the middle of the rack
      - slot the wine bottle into the middle of the rack
      - pick up the wine bottle and put it in the middle slot
      - put the bottle in the centre slot of the rack
  pour_from_cup_to_cup:
    variation: 1
    instructions:
      - pour the maroon cup into the gray cup
      - pour from the maroon cup into the gray cup
      - empty the maroon cup into the grey cup
      - please pour the liquid from the maroon cup into the gray cup
      - tip the maroon cup into the gray one
      - pour what is in the maroon cup into the gray cup
      - could you pour the maroon cup's contents into the gray cup
      - pick up the maroon cup and pour it into the gray cup
      - transfer the liquid from the maroon cup to the gray cup
      - pour out the maroon cup into the gray cup
  stack_blocks:
    variation: 1
    instructions:
      - stack two maroon blocks
      - put two maroon blocks on top of each other
      - please stack 2 of the maroon blocks
      - make a stack of two maroon cubes
      - pile two maroon blocks on top of one another
      - build a tower of 2 maroon blocks
      - stack up two maroon cubes
      - could you stack two of the maroon blocks
      - place two maroon blocks one on top of the other
      - make a tower out of two maroon blocks
  condition_block:
    variation: 1
    instructions:
      - stack two maroon blocks and put the black block on top if there is one
      - build a tower of 2 maroon blocks, then add the black block if it exists
      - stack 2 maroon cubes, and if there is a black cube put it on top
      - make a stack of two maroon blocks and add a black block on top if one exists
      - stack two maroon blocks, then if there is a black block add it to the stack
      - please stack 2 maroon blocks and put a black block on top if there is one
      - build a tower out of two maroon cubes and add the black cube if there is one
      - pile two maroon blocks on top of each other and add the black block if it exists
      - stack two maroon blocks, then place the black block on top if it exists
      - make a two block maroon tower and add a black block if there is one
  stack_cups:
    variation: 1
    instructions:
      - stack the other cups on the maroon cup
      - put the other cups into the maroon cup
      - please stack the remaining cups on top of the maroon cup
      - nest the other two cups in the maroon cup
      - put the other two cups on the maroon cup
      - stack all the other cups onto the maroon cup
      - place the rest of the cups in the maroon cup
      - could you stack the other cups in the maroon cup
      - make a stack of cups on the maroon cup
      - stack the cups on the maroon one
  stack_cups_blocks:
    variation: 1
    instructions:
      - stack the other cups on the cup with the most common block colour
      - find the most common colour of the blocks and stack the other cups on the cup of that colour
      - stack the cups on the cup that has the colour most of the blocks have
      - put the other cups into the cup matching the most common block colour
      - stack the other cups on the cup whose colour most blocks share
      - look at the blocks, find their most common colour, and stack the other cups on the cup with that colour
      - stack the remaining cups on the cup that matches the majority colour of the blocks
      - nest the other cups in the cup that has the most common colour among the blocks
      - stack the cups onto the cup of the colour that most blocks have
      - please stack the other cups on the cup with the most frequent block colour
  place_cups:
    variation: 1
    instructions:
      - put two cups on the cup holder
      - place 2 cups onto the holder
      - please put two of the cups on the cup holder
      - pick up two cups and put them on the cup holder
      - set two cups on the holder
      - could you place two cups on the cup holder
      - put 2 of the cups onto the cup holder
      - place two cups in the cup holder
      - move two cups onto the cup holder
      - put a pair of cups on the cup holder
refuse:
  open_drawer:
    - {text: open the fourth drawer, why: there are only three drawers}
    - {text: open the middle drawer and do not open it, why: contradictory}
    - {text: open the fridge, why: out of vocabulary}
    - {text: smash the middle drawer, why: unsafe}
  close_drawer:
    - {text: close the window, why: out of vocabulary}
    - {text: close the middle drawer on my hand, why: unsafe}
  put_item_in_drawer:
    - {text: put the drawer in the block, why: impossible}
    - {text: put the block in the sixth drawer, why: no such drawer}
  push_buttons:
    - {text: press the purple button, why: no purple button}
    - {text: press the navy button and do not press any buttons, why: contradictory}
    - {text: press the navy button a million times, why: impossible}
  push_button_light:
    - {text: press the button with the same colour as the ceiling, why: no ceiling}
    - {text: turn off the light with a hammer, why: out of vocabulary}
  push_buttons_shape:
    - {text: press the buttons from the smallest to the largest and from the largest to the smallest, why: contradictory}
    - {text: press the triangular button, why: no such shape}
  meat_off_grill:
    - {text: take the fish off the grill, why: no fish}
    - {text: eat the steak, why: out of vocabulary}
    - {text: put the grill on the steak, why: impossible}
  meat_on_grill:
    - {text: put the grill on the table, why: fixed object}
    - {text: light the grill on fire, why: unsafe}
  slide_block_to_color_target:
    - {text: slide the block to the purple target, why: no purple target}
    - {text: slide the block onto the blue target and onto the green target at the same time, why: contradictory}
  close_jar:
    - {text: close the green jar, why: no green jar}
    - {text: throw the lid at the maroon jar, why: unsafe}
  close_jar_banana:
    - {text: close the jar that is closer to the apple, why: no apple}
    - {text: peel the banana, why: out of vocabulary}
  button_close_jar:
    - {text: close the maroon jar or press the button, why: ambiguous choice}
    - {text: press the button and do not close any jar, why: contradictory}
  light_bulb_in:
    - {text: screw the lamp into the bulb, why: impossible}
    - {text: screw in the blue light bulb, why: no blue bulb}
  insert_onto_square_peg:
    - {text: put the ring on the yellow spoke, why: no yellow spoke}
    - {text: bend the maroon spoke, why: out of vocabulary}
  place_wine_at_rack_location:
    - {text: drink the wine, why: out of vocabulary}
    - {text: put the wine bottle in the fifth slot of the rack, why: no such slot}
  pour_from_cup_to_cup:
    - {text: pour the maroon cup into itself, why: impossible}
    - {text: pour the liquid on the floor, why: out of vocabulary}
  stack_blocks:
    - {text: stack 9 maroon blocks, why: not enough blocks}
    - {text: stack two green blocks, why: no green blocks}
    - {text: throw the maroon blocks off the table, why: unsafe}
  condition_block:
    - {text: stack two maroon blocks and put the black block under the table, why: impossible}
  stack_cups:
    - {text: stack the maroon cup inside itself, why: impossible}
    - {text: stack the cups on the purple cup, why: no purple cup}
  stack_cups_blocks:
    - {text: stack the cups on the cup with the rarest colour of the spheres, why: no spheres}
  place_cups:
    - {text: place 5 cups on the cup holder, why: only three cups}
    - {text: break the cups, why: unsafe}
