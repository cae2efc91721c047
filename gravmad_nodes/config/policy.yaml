# Policy node (gravmad_nodes.policy_node): the orchestrator; /task_instruction and run_episode.
/**:
  ros__parameters:
    checkpoint: models/gravmad_base12  # the GravMAD policy (safetensors + config.json)
    sampling_steps: 0                 # diffusion sampling steps; 0 = the checkpoint's fast setting
    seed: 0                           # policy sampling seed; an episode uses seed + its own seed
    max_steps: 25                     # keypose limit of an instruction without a task (a goal's task brings its own)
    camera_namespace: camera          # the front camera: /<ns>/color/image_raw, aligned depth, camera_info, pose
    base_frame: panda_link0
    reset_service: /sim_bridge/reset_task
    check_success_service: /sim_bridge/check_success   # "" = done when the plan's last sub-goal is reached
    service_timeout_s: 30.0           # wall s: detect, plan, GravMap and reset answers
    execute_timeout_s: 120.0          # wall s: one keypose's execution (the executor bounds its own waits)
    input_timeout_s: 2.0              # s (node clock: simulated in simulation) waiting for a fresh camera frame / joint state
    record_dir: ""                    # a folder: each episode's traffic into a bag of its own there (a real robot's --record)
