# Wall time spent in one stage of an episode (detect, plan, gravmap, policy, motion_planning,
# execution), seconds, summed over the episode, and how many times it ran.

string stage
float64 seconds
int32 count
