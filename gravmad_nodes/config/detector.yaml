# Detector node (gravmad_nodes.detector_node): the detect service.
/**:
  ros__parameters:
    backend: manual                   # manual (simulator ground truth, the paper's Manual) | som (Set-of-Mark on RGB-D)
    selector: offline                 # som: offline (scene vocabulary) | vlm (a vision-language model, JSON only)
    llm_config: ""                    # vlm: YAML with base_url, model, api_key_env, ...; "" = defaults + GRAVMAD_LLM_*
    fallback: true                    # vlm: select offline when the model gives no usable answer
    camera_namespaces: [camera]       # colour, aligned depth, camera_info and pose under /<ns>/...; som fuses them all
    ground_truth_topic: /sim_bridge/ground_truth   # manual only
    base_frame: panda_link0
    input_timeout_s: 2.0              # s (node clock) waiting for a camera frame / ground truth newer than the request
