# GravMap node (gravmad_nodes.gravmap_node): the make_gravmap service.
/**:
  ros__parameters:
    checkpoint: models/gravmad_base12  # GravMap settings and workspace of the policy's training; "" = the paper's
    camera_namespace: camera          # aligned depth, camera_info and pose under /<ns>/...
    base_frame: panda_link0
    input_timeout_s: 2.0              # s (node clock) waiting for a depth frame newer than the request
